"""Why the selfish learner leads QUICR on the ring's *model* objective: two tests on the model alone.

On the ring, per_driver (each driver paid its own weighted speed ``w_j v̂_j(k_j)``) ends a little
above QUICR on the model's own G/G*, where no lanes are coupled, so lane coupling cannot be the
reason. This module tests two candidate reasons on the abstract model with the ring's calibrated
utility (no SUMO, seconds of work):

1. **jumpy marginals**: QUICR's reward G(k) − G(k − e_j) differences a piecewise-constant
   (isotonic) speed table, and jumps where the table steps. The same runs on a smoothed table
   (a centred moving average over k, which keeps it non-increasing) show whether the lead goes.
2. **exploration**: every run also evaluates its greedy (ε = 0) policy. If QUICR's greedy policy
   scores at least per_driver's while its ε-greedy episodes score less, the lead is what
   exploring drivers cost near each learner's allocation, not what the learners learned.

Both learners of a run share their seeds' random streams, so they are compared seed by seed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

#: The moving-average window over k of the smoothed speed table (vehicles).
SMOOTHING = 7
CALIBRATION = Path(__file__).resolve().parents[1] / "networks" / "ring9_n50_calibration.csv"


def smoothed_table(table: pd.DataFrame, window: int = SMOOTHING) -> pd.DataFrame:
    """Each lane's ``speed`` column replaced by its centred moving average over k (ends padded with the end values).

    A moving average of a non-increasing sequence is non-increasing, so the table stays a valid
    speed table; its steps are spread over ``window`` vehicles.
    """
    if window < 1 or window % 2 == 0:
        raise ValueError(f"window: an odd number of vehicles >= 1, got {window}")
    half = window // 2
    lanes = []
    for _, rows in table.groupby(["drivers", "lane"], sort=False):
        rows = rows.sort_values("k").copy()
        v = rows["speed"].to_numpy(dtype=float)
        padded = np.concatenate([np.full(half, v[0]), v, np.full(half, v[-1])])
        rows["speed"] = np.convolve(padded, np.ones(window) / window, mode="valid")
        lanes.append(rows)
    return pd.concat(lanes).loc[table.index]


def scenario_text(calibration: Path, *, seeds: int, episodes: int, name: str) -> str:
    """The model-only scenario: the ring's roads and utility table, 50 drivers, T = 8, QUICR and per_driver."""
    return f"""name = "{name}"
model = "abstract"

[roads]
weight = [1, 5, 10, 1, 5, 10, 1, 5, 10]
utility = "calibrated"
calibration = "{calibration.as_posix()}"

[drivers]
count = 50

[episode]
kind = "multi-step"
horizon = 8

[learning]
algorithms = ["quicr", "per_driver"]
episodes = {episodes}
epsilon = 0.05
alpha = 0.5
seeds = {seeds}
eval_every = {max(1, episodes // 10)}
"""


def per_seed(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per (algorithm, seed): the ε-greedy final (last 10 % of training episodes) and the last greedy evaluation."""
    from quicr_traffic.tables import evaluation_rows, training_rows

    train = training_rows(episodes)
    n = int(train["episode"].max()) + 1
    final = train[train["episode"] >= n - max(1, n // 10)].groupby(["algorithm", "seed"])["performance"].mean()
    greedy = evaluation_rows(episodes)
    greedy = greedy[greedy["episode"] == greedy["episode"].max()].groupby(["algorithm", "seed"])["performance"].mean()
    return pd.DataFrame({"final": final, "greedy": greedy})


def run(data: Path, *, quick: bool, workers: int | None) -> dict[str, pd.DataFrame]:
    """Both tables' runs (resumable, under ``data``); per table, the per-seed values of :func:`per_seed`."""
    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.study import run_study

    seeds, episodes = (2, 200) if quick else (10, 2000)
    data.mkdir(parents=True, exist_ok=True)
    smooth = data / "ring9_n50_calibration_smoothed.csv"
    table = pd.read_csv(CALIBRATION)
    smoothed_table(table).to_csv(smooth, index=False)
    out = {}
    for label, path in (("isotonic", CALIBRATION), ("smoothed", smooth)):
        s = scenario_io.loads(scenario_text(path, seeds=seeds, episodes=episodes, name=f"ring-model-{label}"))
        result = run_study(s, data / label, workers=workers, progress=False, plots=False)
        out[label] = per_seed(result.episodes)
    return out


def reading(per_table: dict[str, pd.DataFrame]) -> list[str]:
    """The tests' table and what it says, each clause gated on its numbers (rule 2's test: p < 0.05 and CI off 0)."""
    from analysis import curves
    from analysis.text import markdown_table

    rows, lead = [], {}
    for label, values in per_table.items():
        wide = {score: values[score].unstack("algorithm") for score in ("final", "greedy")}
        for score, name in (("final", "ε-greedy final (last 10 %)"), ("greedy", "greedy (ε = 0), last evaluation")):
            pair = wide[score][["per_driver", "quicr"]].dropna()
            c = curves.compare(pair["per_driver"].to_numpy(), pair["quicr"].to_numpy())
            above = bool(c.p_value < curves.ALPHA and c.ci[0] > 0)
            below = bool(c.p_value < curves.ALPHA and c.ci[1] < 0)
            lead[label, score] = "above" if above else "below" if below else "level"
            rows.append({"speed table": label, "score": name, "per_driver": pair["per_driver"].mean(),
                         "QUICR": pair["quicr"].mean(), "per_driver − QUICR (paired)": c.text()})
    lines = ["**Why per_driver leads on the model's objective: two tests on the model alone** "
             "(`analysis/ring_selfish.py`: the abstract model with the 50-driver ring's calibrated utility, no SUMO; "
             f"the same runs on the table smoothed by a {SMOOTHING}-vehicle moving average; greedy evaluations "
             "during training):", "", markdown_table(pd.DataFrame(rows)), ""]
    said = []
    if lead.get(("isotonic", "final")) == "above":
        if lead.get(("smoothed", "final")) == "above":
            said.append("On the smoothed table per_driver still ends above QUICR in the ε-greedy episodes, so the "
                        "steps of the isotonic table (QUICR's jumpy marginals) do not explain the lead.")
        else:
            said.append("On the smoothed table the lead is gone: the isotonic table's steps (QUICR's jumpy marginals) "
                        "are a sufficient reason for it here.")
        if lead.get(("isotonic", "greedy")) == "below":
            said.append("Greedy (ε = 0), per_driver ends below QUICR: the lead is in the exploring episodes, not in "
                        "the learned policies; exploring drivers cost more near QUICR's allocation than near "
                        "per_driver's.")
        elif lead.get(("isotonic", "greedy")) == "level":
            said.append("Greedy (ε = 0), the two do not differ significantly (QUICR's mean is "
                        + ("higher" if rows[1]["QUICR"] > rows[1]["per_driver"] else "lower")
                        + "): the lead is not established in the learned policies, only in the exploring episodes.")
        else:
            said.append("Greedy (ε = 0), per_driver still ends above QUICR: the lead is in the learned policies.")
    else:
        said.append("Here per_driver does not end significantly above QUICR in the ε-greedy episodes, so there is no "
                    "lead to explain.")
    return lines + [" ".join(said), ""]
