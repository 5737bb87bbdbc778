"""The freeway study: does QUICR's credit assignment help real traffic, taught and judged by SUMO?

    python -m analysis.freeway_study                     # 10 seeds x 2,000 episodes; inserts into REPORT.md
    python -m analysis.freeway_study --quick --out DIR   # minutes; writes DIR/data/freeway/freeway_section.md only

The five learners on the shipped ``sumo_freeway`` test bed (50 drivers, 3 lanes, limits
12/30/30 m/s rising to the left, a measured Tragedy of the Commons) are trained twice:

* ``rewards = "model"``: every reward from the neighbour-aware lane model fitted to SUMO;
* ``rewards = "measured"``: every reward measured by SUMO, QUICR's and DL's counterfactuals
  re-simulated from the saved state of the measured interval.

Both are judged by SUMO on its own objective, the throughput Σ_i v_i of the settled interval
(after every requested lane change has completed or been cancelled), divided by the best
measured allocation. A second score places each run's final allocation afresh, without lane
changes, and measures it on the normaliser's own SUMO seeds. The seed's claims become rows of a verdict table
through :mod:`analysis.curves` (rule 1 withholds a verdict below 10 seeds or below the
scenario's episode budget). Every comparison is paired by seed.

It writes one section of ``analysis/REPORT.md`` between ``<!-- freeway-study:start -->`` and
``<!-- freeway-study:end -->`` and its figures ``analysis/figures/freeway_*.png``. Runs go
through :func:`quicr_traffic.study.run_study` into ``--data`` and resume.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.freeway_runs import (
    ALGORITHMS,
    JUDGED,
    REWARDS,
    TEACHER,
    Budget,
    final_allocations,
    model_agreement,
    per_seed_scores,
    run_learning,
    sumo_judgements,
)
from analysis.outline import number, subtitle
from analysis.verdicts import SENSITIVITY
from analysis.studies import record_time

ROOT = Path(__file__).resolve().parents[1]
START, END = "<!-- freeway-study:start -->", "<!-- freeway-study:end -->"
DRIVERS = 50


#: The issue's budget, the scenario's own: 10 seeds x 2,000 episodes.
FULL = Budget(seeds=10, episodes=2000)
QUICK = Budget(seeds=2, episodes=8)


#: The order the runs are computed in, per reward source. Measured rewards cost most, so a pass
#: stopped part-way has finished the runs the plain answer reads first (QUICR, Q, DL), and the
#: extension (per_driver) last.
RUN_ORDER = {"model": ALGORITHMS, "measured": ("quicr", "q", "dl", "local", "per_driver")}


def scenario_for(rewards: str, budget: Budget):
    """The shipped ``sumo_freeway`` with the study's budget and reward source."""
    from quicr_traffic import scenario as scenario_io

    s = scenario_io.with_overrides(scenario_io.builtin("sumo_freeway"), seeds=budget.seeds,
                                   episodes=budget.episodes, algorithms=RUN_ORDER[rewards], rewards=rewards)
    return replace(s, name=f"freeway-study-{rewards}")


# --------------------------------------------------------------------------- SUMO's own measurements


def larger_refusal(drivers: int) -> str | None:
    """Why ``sumo_freeway`` at ``drivers`` is refused (the scenario check's one line), or None if it is not."""
    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.errors import QuicrError

    try:
        scenario_io.with_overrides(scenario_io.builtin("sumo_freeway"), drivers=(drivers,))
    except QuicrError as exc:
        return str(exc).split(": ", 1)[-1].replace(f"{ROOT}/", "")
    return None


def sumo_curves(episodes: pd.DataFrame) -> pd.DataFrame:
    """The episodes with ``performance`` replaced by SUMO's score (measured / best measured)."""
    from quicr_traffic import plots

    return plots.measured_performance(episodes)


# --------------------------------------------------------------------------- the claims


def _effect(c) -> str:
    from analysis import curves

    return c.text() if isinstance(c, curves.Untested) else (
        f"{c.difference:+.3f} [{c.ci[0]:+.3f}, {c.ci[1]:+.3f}], p = {c.p_value:.2g}, n = {c.n}")


#: The two scores the rule-2 claims are judged on, as the claim cells name them (after the verdict table's variant
#: dash). The score in the episodes is primary: the seed's sentences are about learning curves, what the drivers
#: get in the episodes they learn in; the final allocation placed afresh is where they end, without exploration.
PRIMARY = "score in the episodes (primary)"
PLACED = "final allocation placed afresh"
#: The seed's sentence of the Tragedy, judged by rule 4 (its fall from the start printed beside, as evidence).
TRAGEDY = "Local Q rises early, then falls (the Tragedy)"
#: Columns of :func:`claim_rows` that :func:`answer` reads and the claim table does not print.
HIDDEN = ("rule 2 alone", "QUICR learned", "episode 0", "QUICR final")


def claim_name(claim: str, score: str) -> str:
    """A rule-2 claim on one score, as its cell reads: ``QUICR ends above DL — score in the episodes (primary)``."""
    from analysis.verdicts import VARIANT

    return f"{claim} {VARIANT} {score}"


def local_start_and_final(scored: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Local Q's mean per seed over its first 5 % of episodes and over its final 10 %, shape ``(seeds,)`` each."""
    from analysis import curves

    matrix, _ = curves.seed_matrix(scored, "local")
    return matrix[:, : curves.early_episodes(matrix.shape[1])].mean(axis=1), curves.final_per_seed(matrix)


def _room(stats: dict) -> str:
    """Rule 4's room to rise on the score (:func:`analysis.curves.room_to_rise`), said where there is none."""
    from analysis import curves

    if curves.room_to_rise(stats):
        return ""
    start = float(np.mean([s.first.mean() for s in stats.values()]))
    best = max(stats, key=lambda a: stats[a].final_mean)
    return (f"; no room to rise: the best final, {best}'s {stats[best].final_mean:.3f}, is "
            f"{stats[best].final_mean - start:+.3f} from episode 0's {start:.3f}, not more than rule 4's "
            f"{curves.RISE_AND_DROP}")


def _no_p(c) -> str:
    """A comparison printed as a description: no p, so that the verdict table's multiplicity count (every p a row
    prints; analysis/verdicts.py) and the p the row's verdict rests on stay those of the row's own tests."""
    from analysis import curves

    return (c.text() if isinstance(c, curves.Untested)
            else f"{c.difference:+.3f} [{c.ci[0]:+.3f}, {c.ci[1]:+.3f}], n = {c.n}")


def local_fall(scored: pd.DataFrame, lead) -> str:
    """Local Q's own fall, printed beside QUICR's lead over it (``lead``, rule 2's comparison): each seed's first
    5 % of episodes minus its final, paired by seed, with its 95 % CI, and the share of the lead it makes up when
    both are positive.

    A lead over a learner that falls from its start is partly that fall, not QUICR's learning; the verdict stays
    rule 2's on the finals, and this says how much of the lead the fall is.
    """
    from analysis import curves

    fall = curves.compare(*local_start_and_final(scored))
    share = (f" ({fall.difference / lead.difference:.0%} of the lead)"
             if fall.difference > 0 and lead.difference > 0 else "")
    return f"Local Q's own fall, its first 5 % of episodes − its final: {_no_p(fall)}{share}"


def claim_rows(episodes: pd.DataFrame, finals: pd.DataFrame, enough, rewards: str) -> list[dict]:
    """The seed's claims on SUMO's score, each a verdict by :mod:`analysis.curves`.

    Rule 1 is applied per claim: ``enough(learners)`` says whether the learners a claim names all
    ran the full budget (a study stopped part-way judges what it finished, and nothing else); its budget test
    reads the score in the episodes (:func:`analysis.curves.settle`), and a placed-afresh row is settled when both
    its learners' scores in the episodes are. A claim that QUICR ends above a rival needs QUICR to have learned
    on its score in the episodes (:func:`analysis.curves.learned_of`, each seed's episode 0 for the random level:
    the freeway has no exact one). The rows carry :data:`HIDDEN` columns for :func:`answer`.
    """
    from analysis import curves
    from analysis.text import verdict_words

    def word(learners, holds: bool | None, partly: bool = False) -> str:
        return verdict_words(enough(learners))(holds, partly)

    scored = sumo_curves(episodes)
    stats = {a: curves.curve_stats(scored, a) for a in ALGORITHMS if a in set(scored["algorithm"])}
    quicr = curves.learned_of(stats["quicr"], None, "QUICR") if "quicr" in stats else None
    rows = []
    for rival, claim in (("q", "QUICR ends above Q (global reward)"),
                         ("local", "QUICR ends above Local Q"),
                         ("dl", "QUICR ends above DL")):
        for score, name in (("sumo", PRIMARY), ("placed", PLACED)):
            wide = finals[score].unstack("algorithm")
            if not {"quicr", rival} <= set(wide):
                continue
            pair = wide[["quicr", rival]].dropna()
            holds, c = curves.above(pair["quicr"].to_numpy(), pair[rival].to_numpy())
            pairs = ("quicr", rival)
            # Rule 1's halves, where the pair's seeds are the curves' (a study stopped part-way is rule 1's anyway).
            halves = {a: stats[a].half_final for a in pairs if stats[a].half_final.size == len(pair)}
            if score == "sumo":
                settled, note = curves.settle(lambda f: curves.above(f["quicr"], f[rival])[0],
                                              {a: pair[a].to_numpy() for a in pairs}, halves)
            else:
                up = [a for a in pairs if a in halves and curves.still_rising(stats[a])]
                settled, note = ((holds, "") if not up else
                                 (None, f"rule 1 (budget): {' and '.join(up)} still rising in the episodes, and a "
                                        "placed allocation has no half-budget value: not settled"))
            # Local Q is the rival the seed says collapses (the Tragedy): its own fall is printed with the lead.
            fall = f"; {local_fall(scored, c)}" if rival == "local" and score == "sumo" else ""
            said = f"; {note}" if note else ""
            rows.append({"rewards": rewards, "seed's claim": claim_name(claim, name),
                         "verdict": word(pairs, curves.favoured(settled, quicr, contradicted=curves.against(c))),
                         "effect": (curves.degenerate_note(settled, quicr, contradicted=curves.against(c))
                                    if enough(pairs) else "")
                                   + _effect(c) + fall + said + f"; {quicr.text()}"
                                   # The primary score gives the sentence its verdict; placed afresh is read beside it.
                                   + ("" if score == "sumo" else f"; {SENSITIVITY} the score placed afresh"),
                         "rule 2 alone": bool(holds), "QUICR learned": quicr.decided,
                         "episode 0": float(stats["quicr"].first.mean()),
                         "QUICR final": float(stats["quicr"].final_mean)})
    if "local" in stats:
        # Rule 4, the seed's sentence whole; on the freeway the random start is already near the top, so Local Q may
        # fall from its start without rising first: that fall is printed beside, as evidence, without a test.
        s = stats["local"]
        _, _, drop = curves.rises_then_falls(s)
        _, up = curves.rise(s)
        w = curves.window_size(s.episodes)
        start, final = local_start_and_final(scored)
        rows.append({"rewards": rewards, "seed's claim": TRAGEDY,
                     "verdict": curves.rule4_word(stats, "local", lambda *a: word(("local",), *a)),
                     "effect": f"clear peak {s.clear_peak:.3f} at episode {s.clear_peak_episode} (windows ending at "
                               f"episode {2 * w - 1} or later); on the odd seeds, the window at episode "
                               f"{s.held_out_peak_episode} (located on the even seeds) − final: {_effect(drop)}; it "
                               f"rises, that window − the first {w} episodes: {_effect(up)}; beside rule 4, its fall "
                               f"from its start: first 5 % {s.early:.3f}, final {s.final_mean:.3f}, first 5 % − final "
                               f"{_no_p(curves.compare(start, final))}" + _room(stats),
                     "rule 2 alone": False, "QUICR learned": None})
    if {"q", "quicr"} <= set(stats):
        holds = curves.learns_slowly(stats["q"], stats["quicr"])
        budget = stats["q"].episodes
        rows.append({"rewards": rewards, "seed's claim": SLOW,
                     "verdict": word(("q", "quicr"), holds),
                     "effect": f"Q {curves.speed_text(stats['q'].to_level, budget)}; "
                               f"QUICR {curves.speed_text(stats['quicr'].to_level, budget)}",
                     "rule 2 alone": False, "QUICR learned": None})
    return rows


def paired_rows(finals: pd.DataFrame, rewards: str) -> list[dict]:
    """QUICR against each rival on each score, paired by seed (``per_driver`` as the extension)."""
    from analysis import curves

    rows = []
    for score, label in (("sumo", "SUMO, in the episodes"), ("placed", "SUMO, placed afresh"),
                         ("model", "model G/G*"), ("throughput", "throughput, veh·km/h")):
        wide = finals[score].unstack("algorithm")
        if "quicr" not in wide:  # a study stopped before QUICR's runs
            continue
        for rival in (a for a in ALGORITHMS if a != "quicr" and a in wide):
            pair = wide[["quicr", rival]].dropna()
            c = curves.compare(pair["quicr"].to_numpy(), pair[rival].to_numpy())
            rows.append({"rewards": rewards, "score": label, "QUICR vs": rival, "n": c.n,
                         "QUICR": float(pair["quicr"].mean()), "rival": float(pair[rival].mean()),
                         "difference": c.difference, "95 % CI": _ci(c.ci, 1 if score == "throughput" else 3),
                         "p (sign-flip)": c.p_value})
    return rows


def _ci(ci: tuple[float, float], digits: int) -> str:
    lo, hi = ci
    return f"[{lo:+.{digits}f}, {hi:+.{digits}f}]" if np.isfinite(lo) and np.isfinite(hi) else "—"


def source_rows(finals: dict[str, pd.DataFrame]) -> list[dict]:
    """Each learner taught by SUMO's measurements against the same learner taught by the model, paired by seed."""
    from analysis import curves

    if not set(REWARDS) <= set(finals):
        return []
    rows = []
    present = set.intersection(*(set(finals[r].index.get_level_values("algorithm")) for r in REWARDS))
    for algorithm in (a for a in ALGORITHMS if a in present):
        measured = finals["measured"]["sumo"].xs(algorithm, level="algorithm", drop_level=True)
        model = finals["model"]["sumo"].xs(algorithm, level="algorithm", drop_level=True)
        both = pd.concat([measured.rename("measured"), model.rename("model")], axis=1).dropna()
        if both.empty:
            continue
        c = curves.compare(both["measured"].to_numpy(), both["model"].to_numpy())
        rows.append({"learner": algorithm, "n": c.n, "taught by SUMO": float(both["measured"].mean()),
                     "taught by the model": float(both["model"].mean()), "difference": c.difference,
                     "95 % CI": _ci(c.ci, 3), "p (sign-flip)": c.p_value})
    return rows


#: The rule-5 claim of the claims table.
SLOW = "Q learns slowly (episodes to 90 % ≥ 3× QUICR's)"


def primary_note(stats: dict[str, dict], finals: dict[str, pd.DataFrame], claims: pd.DataFrame) -> str:
    """Why the score in the episodes is the primary one, and how little the aligned learners move on it (computed).

    Args:
        stats: per reward source, each learner's :class:`analysis.curves.CurveStats` on SUMO's score.
        finals: per reward source, :func:`analysis.freeway_runs.per_seed_scores`.
        claims: :func:`claim_rows` of every source, for rule 5's verdicts.
    """
    from analysis import curves

    moves, dl = [], []
    for r, frame in finals.items():
        present = set(frame.index.get_level_values("algorithm"))
        if {"quicr", "dl"} <= present:
            gap = {score: (frame.xs("quicr", level="algorithm")[score].mean()
                           - frame.xs("dl", level="algorithm")[score].mean()) for score in ("sumo", "placed")}
            dl.append(f"taught by {TEACHER[r]}, {gap['sumo']:+.3f} in the episodes and {gap['placed']:+.3f} "
                      "placed afresh")
        said = [f"{a} {stats[r][a].early:.3f} → {frame.xs(a, level='algorithm')['sumo'].mean():.3f}"
                for a in ("quicr", "q", "dl") if a in present and a in stats[r]]
        if said:
            tested = {a: curves.learned_of(stats[r][a], None).ok for a in ("quicr", "q", "dl") if a in stats[r]}
            done = [a for a, ok in tested.items() if ok]
            moves.append(f"taught by {TEACHER[r]}: " + ", ".join(said) + "; "
                         + (f"learned: {', '.join(done)}" if done else f"none of {', '.join(tested)} has learned"))
    slow = claims[claims["seed's claim"] == SLOW]["verdict"] if not claims.empty else pd.Series(dtype=object)
    # Rule 5 withholds its verdict when QUICR's median seed never reaches the level: say so only when that is why.
    censored = (f". QUICR's median seed does not reach {curves.LEVEL * 100:.0f} % of the best measured allocation in the "
                "episodes, which is why rule 5 (\"Q learns slowly\") gives no verdict"
                if len(slow) and (slow == curves.NO_VERDICT).all()
                and all("quicr" in st and np.isinf(curves.censored_median(st["quicr"].to_level)) for st in stats.values())
                else "")
    return (
        "**Which score decides.** The verdicts on the primary score, SUMO's in the episodes, are the section's "
        "answer: the seed's sentences are about learning curves, what the drivers get in the episodes they learn in "
        "(exploration and the traffic their own lane changes leave included). Placed afresh is the second reading: "
        "where the learners' drivers end, placed without lane changes. They can disagree, as on QUICR − DL ("
        f"{'; '.join(dl)}; the rows above give each its verdict, and the verdict table counts the placed-afresh rows "
        "apart, as sensitivity readings, so that the seed's sentences take their verdicts from the primary score "
        "alone). On the primary score, the aligned learners' first "
        "5 % of episodes → final, and rule 2's learned test of each (its final above each seed's episode 0, paired "
        f"over seeds; the rows give QUICR's): {'; '.join(moves)}{censored}."
    )


def _rests(mine: pd.DataFrame, against: dict[str, str], lost: list[str]) -> str:
    """The p each not consistent row rests on (its comparison, the first p of its effect), and whether it is
    borderline, as the verdict table marks it (:mod:`analysis.verdicts`)."""
    import re

    from analysis.verdicts import BORDERLINE

    said = []
    for name in lost:
        p = float(re.search(r"\bp = ([0-9.]+(?:e-?\d+)?)", str(mine.loc[against[name], "effect"])).group(1))
        said.append(f"against {name} on p = {p:.2g}" + (f", borderline ({BORDERLINE:g} ≤ p < 0.05)"
                                                      if p >= BORDERLINE else ""))
    return ("each verdict rests on its comparison: " + "; ".join(said)
            + "; the verdict table marks which Holm's correction over the report keeps")


def answer(claims: pd.DataFrame) -> str:
    """The section's plain answer, from the three verdicts of QUICR against its rivals under measured rewards.

    Where the claim rows say that QUICR has not learned (their ``QUICR learned`` column), the answer says so first,
    and names the rivals it ends above by rule 2 alone, which the verdicts do not count.
    """
    from analysis.curves import MIN_SEEDS

    mine = claims[claims["rewards"] == "measured"].set_index("seed's claim") if not claims.empty else pd.DataFrame()
    measured = mine["verdict"] if not mine.empty else pd.Series(dtype=object)
    against = {"Q": claim_name("QUICR ends above Q (global reward)", PRIMARY),
               "DL": claim_name("QUICR ends above DL", PRIMARY),
               "Local Q": claim_name("QUICR ends above Local Q", PRIMARY)}
    verdict = {name: measured.get(claim, "**no verdict**") for name, claim in against.items()}
    won = [name for name, v in verdict.items() if v == "**consistent**"]
    lost = [name for name, v in verdict.items() if v == "**not consistent**"]
    open_ = [name for name, v in verdict.items() if v == "**no verdict**"]
    where = "(paired by seed; the verdicts above, every comparison below)"
    learned = mine["QUICR learned"] if "QUICR learned" in mine else pd.Series(dtype=object)
    learned = learned[[c for c in against.values() if c in learned.index]]
    ahead = [name for name, claim in against.items()
             if "rule 2 alone" in mine and claim in mine.index and bool(mine.loc[claim, "rule 2 alone"])]
    alone = (f"; by rule 2 alone it ends above {', '.join(ahead)}"
             + (", and the claims table sets Local Q's own fall from its start beside that lead" if "Local Q" in ahead
                else "") if ahead else "")
    rule = ("(The answer is read off the rule-2 verdicts on the primary score against Q, Local Q and DL, with QUICR's "
            "learned test: yes when QUICR ends above all of them, no when above none, in part otherwise; no answer "
            "when the learned test cannot decide.)")
    marked = [c for c in against.values() if "effect" in mine and c in mine.index
              and str(mine.loc[c, "effect"]).startswith("**degenerate**")]
    if len(learned) and learned.isna().all() and marked:
        start = mine["episode 0"].dropna() if "episode 0" in mine else pd.Series(dtype=float)
        final = mine["QUICR final"].dropna() if "QUICR final" in mine else pd.Series(dtype=float)
        level = (f": episode 0, every learner's uniformly random start, already scores {start.iloc[0]:.3f}, and "
                 f"QUICR ends at {final.iloc[0]:.3f}" if len(start) and len(final) else "")
        return (f"**Not decided: the test bed cannot separate the aligned learners.** Taught by SUMO's own "
                f"measurements, on SUMO's objective {where}: QUICR's learned test cannot decide (its final in the "
                "episodes is neither shown above nor shown below its episode 0, rule 2)"
                f"{level}; so its rows are degenerate and no verdict says whether QUICR's counterfactual helps"
                + (f"; not consistent against {' and '.join(lost)}, which end{'s' if len(lost) == 1 else ''} "
                   f"significantly above it ({_rests(mine, against, lost)})" if lost else "")
                + f"{alone}. {rule}")
    if len(learned) and all(x is False or x == False for x in learned):  # noqa: E712 (numpy booleans too)
        return (f"**No.** Taught by SUMO's own measurements, on SUMO's objective {where}: QUICR has not learned (its "
                "final in the episodes is significantly below its episode 0, rule 2), so no "
                f"lead over a rival is the seed's \"better\"{alone}. {rule}")
    if not won and not lost:
        return (f"**No verdict** (rule 1): under measured rewards the learners ran below {MIN_SEEDS} seeds × "
                f"{FULL.episodes:,} episodes, so whether QUICR's counterfactual helps on SUMO's own objective is not "
                "decided here; the tables describe what ran.")
    said = []
    if won:
        said.append(f"QUICR ends significantly above {', '.join(won)}")
    if lost:
        said.append(("but not above " if won else "QUICR does not end significantly above ") + ", ".join(lost))
    text = " ".join(said) if len(said) < 2 else f"{said[0]}, {said[1]}"
    if "Local Q" in won:
        text += "; beside that verdict, the claims table gives how much of the lead over Local Q is Local Q's own fall"
    if open_:
        text += f"; against {', '.join(open_)} the runs that finished are too few for a verdict (rule 1)"
    if won and lost:
        head = "**In part.**"
    elif won:
        head = "**Yes.**" if not open_ else "**Yes, where judged.**"
    else:
        head = "**No.**" if not open_ else "**No, where judged.**"
    return (f"{head} Taught by SUMO's own measurements, on SUMO's objective {where}: {text}. (The answer is read off "
            "the rule-2 verdicts on the primary score against Q, Local Q and DL: yes when QUICR ends above all of them, no when above none, "
            "in part otherwise.)")


# --------------------------------------------------------------------------- the section


#: The freeway curves' reference line: where every learner starts.
START_LINE = "episode 0 (every learner's random start)"


def _fig_curves(learning: dict):
    from quicr_traffic import plots
    from quicr_traffic.tables import training_rows

    labels = {r: f"taught by {TEACHER[r]}" for r in learning}
    frames = [sumo_curves(episodes).assign(model=labels[r]) for r, (episodes, _, _) in learning.items()]
    fig = plots.learning_curves(pd.concat(frames), ylabel="SUMO throughput / best measured",
                                title="SUMO freeway, 50 drivers: SUMO's score in the episodes")
    # Episode 0 is the same random episode for every learner (all Q-tables zero): the start the Tragedy rows
    # measure Local Q's fall from, drawn in each panel. The freeway has no exact random level to draw instead.
    start = {labels[r]: float(training_rows(f)[lambda t: t["episode"] == 0]["performance"].mean())
             for r, f in zip(learning, frames)}
    # The panels come in the sorted order of their labels; each is titled by who taught it.
    for ax, label in zip(fig.axes, sorted(labels.values())):
        ax.set_title(label, fontsize=10)
        ax.axhline(start[label], color="0.3", ls=":", lw=1.2, label=START_LINE)
    entries: dict[str, object] = {}
    for ax in fig.axes:
        for handle, name in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(name, handle)
    fig.legends.clear()
    fig.legend(list(entries.values()), list(entries), loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8,
               frameon=False)
    return fig


def _fig_finals(finals: dict[str, pd.DataFrame]):
    from quicr_traffic.plots import COLORS, LABELS
    from analysis.canvas import pyplot as _pyplot

    plt = _pyplot()
    scores = (("sumo", "in the episodes"), ("placed", "final allocation placed afresh"))
    fig, axes = plt.subplots(1, len(finals), figsize=(5.6 * len(finals), 4.2), squeeze=False, sharey=True)
    for ax, (rewards, frame) in zip(axes.flat, finals.items()):
        for x, algorithm in enumerate(a for a in ALGORITHMS if a in frame.index.get_level_values("algorithm")):
            rows = frame.xs(algorithm, level="algorithm")
            for offset, (score, _), marker in zip((-0.15, 0.15), scores, ("o", "s")):
                values = rows[score].to_numpy()
                ax.scatter(np.full(values.size, x + offset), values, color=COLORS.get(algorithm), marker=marker,
                           s=18, alpha=0.6)
                ax.plot([x + offset - 0.1, x + offset + 0.1], [values.mean()] * 2, color="black", lw=1.5)
        names = [a for a in ALGORITHMS if a in frame.index.get_level_values("algorithm")]
        ax.set_xticks(range(len(names)), [LABELS.get(a, a) for a in names], rotation=20)
        ax.set_title(f"taught by {TEACHER[rewards]}")
        ax.grid(alpha=0.3, axis="y")
    axes.flat[0].set_ylabel("SUMO throughput / best measured")
    for (score, label), marker in zip(scores, ("o", "s")):
        axes.flat[-1].scatter([], [], color="grey", marker=marker, label=label)
    axes.flat[-1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, title="per seed; bar = mean")
    fig.tight_layout()
    return fig


def _hms(seconds: float) -> str:
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 60:.0f} min" if seconds >= 120 else f"{seconds:.0f} s"


def write_section(learning: dict, judged: dict, budget: Budget, figures: Path, quick: bool,
                  larger: list[str] | None = None) -> str:
    """The section's Markdown from the learning runs and SUMO's judgements; figures go to ``figures``.

    ``larger``: the 500-driver part's lines (:func:`analysis.freeway_larger.part`), placed last.
    """
    from analysis import curves
    from analysis.text import QUICK_DPI, markdown_table, p_floor
    from quicr_traffic import plots
    from quicr_traffic.tables import training_rows

    dpi = QUICK_DPI if quick else plots.SAVE_DPI
    figures.mkdir(parents=True, exist_ok=True)
    best = judged["best"]
    normaliser = {r: float(e["measured_optimum"].iloc[0]) for r, (e, _, _) in learning.items()}
    # The runs recorded their normaliser; the Tragedy table's is searched again here, the same way.
    # They differ only if SUMO or the network changed between the runs and this write-up.
    drift = {r: v for r, v in normaliser.items() if not np.isclose(v, best.value, rtol=1e-9)}
    finals = {r: per_seed_scores(e, judged["placed"], normaliser[r]) for r, (e, _, _) in learning.items()}
    runs = {r: e.groupby("algorithm")["seed"].nunique() for r, (e, _, _) in learning.items()}
    episodes_run = {r: int(training_rows(e)["episode"].max()) + 1 for r, (e, _, _) in learning.items()}
    # Rule 1 per claim: every learner it names ran the full budget (per_driver is compared, never judged).
    def enough_for(r: str):
        return lambda learners: all(curves.enough(int(runs[r].get(a, 0)), episodes_run[r], FULL.episodes)
                                    for a in learners)

    ok = {r: enough_for(r)(JUDGED) for r in learning}
    claims = pd.DataFrame([row for r, (e, _, _) in learning.items()
                           for row in claim_rows(e, finals[r], enough_for(r), r)])
    command = "python -m analysis.freeway_study" + (" --quick" if quick else "")
    lines = [START, subtitle("freeway", "SUMO that teaches: the freeway test bed"), ""]
    lines += [
        f"Sections {number('sumo', 1)}–{number('ring')} train the learners on a model and let SUMO only judge them. "
        "Here SUMO also teaches. "
        "The test bed is `sumo_freeway`: a closed 3-lane loop of 500 m per lane (a periodic test bed, not a "
        "road) whose lane limits rise from the rightmost lane, 12/30/30 m/s, as real roads' do; its design was "
        "chosen by measurement for a Tragedy of the Commons (docs/sumo-freeway-design.md). The objective is "
        "SUMO's unweighted throughput Σ_i v_i over the settled interval after the last decision, once every "
        "requested lane change has completed or been cancelled (veh·m/s; ×3.6 gives veh·km/h travelled). "
        "Each learner is trained twice on the same seeds: **taught by the model** (`rewards = \"model\"`: every "
        "reward from the neighbour-aware lane model fitted to SUMO) and **taught by SUMO** (`rewards = "
        "\"measured\"`: the factual terms measured in the episode, QUICR's and DL's counterfactuals re-simulated "
        "from SUMO's saved state with one vehicle removed or moved). Both are judged the same way.",
        "",
        f"**Scores.** *In the episodes*: SUMO's throughput over the settled interval, mean of the last 10 % of "
        f"episodes, divided by the **best measured allocation** ({best.value:.1f} veh·m/s: a steepest ascent on "
        f"SUMO's objective from the model optimum, {judged['seeds']} SUMO seeds per allocation"
        + ("" if not drift else "; the runs recorded " + ", ".join(f"{v:.1f} (taught by {TEACHER[r]})"
                                                                 for r, v in drift.items()) + ", and scores use those")
        + "). *Placed afresh*: "
        "each run's final allocation (the mean of its last 10 % of episodes, rounded) placed on the loop without "
        "lane changes and measured on the same seeds as the normaliser. *Model*: the model's `G/G*`.",
        "",
        f"**What ran** (`{command}`), 50 drivers, {budget.episodes} episodes per run; seeds finished per "
        "learner: " + "; ".join(f"taught by {TEACHER[r]}: " + ", ".join(f"{a} {int(runs[r].get(a, 0))}"
                                                                      for a in ALGORITHMS)
                               for r in learning) + ". "
        + "; ".join(f"learning taught by {TEACHER[r]}: " + (
            f"{_hms(t['learning_s'])} wall" + ("" if t.get("complete", True) else " (the last pass, resumed)")
            if "learning_s" in t else "stopped part-way, not timed") for r, (_, _, t) in learning.items()) + ".",
        "",
    ]
    short = [TEACHER[r] for r in learning if not ok[r]]
    if short:
        lines += [f"Rule 1: taught by {' and by '.join(short)}, some of the seed's learners ran below "
                  f"{curves.MIN_SEEDS} seeds × {FULL.episodes} episodes; a claim naming one of them is **no "
                  "verdict**, and the numbers describe what ran.", ""]

    # The Tragedy on the test bed, measured as the learners are judged.
    opt, selfish = judged["model_optimum"], judged["selfish"]
    tragedy = pd.DataFrame([
        {"allocation": "best measured", "lanes 0/1/2": "/".join(map(str, best.occupancy)),
         "measured / best measured": 1.0},
        {"allocation": "model optimum", "lanes 0/1/2": "/".join(map(str, opt.occupancy)),
         "measured / best measured": best.start_value / best.value},
        {"allocation": "selfish equilibrium of the model", "lanes 0/1/2": "/".join(map(str, selfish)),
         "measured / best measured": judged["selfish_measured"] / best.value},
    ])
    lines += [
        "**The Tragedy on the test bed.** Best-response dynamics of the selfish game on the model (each driver "
        "maximising its own lane speed) from the uniform allocation, placed and measured:", "",
        markdown_table(tragedy), "",
        f"The model optimum's measured regret is {1 - best.start_value / best.value:.1%} of the best measured "
        f"allocation; the selfish equilibrium measures {judged['selfish_measured'] / best.value:.3f} of it "
        f"(the model says {judged['selfish_model'] / opt.value:.3f} of its own optimum).", "",
    ]
    agreement = model_agreement(judged)
    lines += [f"**The neighbour model on the learners' final allocations** (the {agreement['n']} distinct ones of "
              f"both halves, placed afresh): its `G` against SUMO's, r = {agreement['r']:.3f}, relative mean "
              f"absolute error {agreement['mae']:.1%} (docs/sumo-freeway-design.md validates it on 120 near-optimal "
              "allocations too).", ""]

    stats = {r: {a: curves.curve_stats(sumo_curves(e), a) for a in set(e["algorithm"])}
             for r, (e, _, _) in learning.items()}

    def spread(values: pd.Series) -> str:
        return f"{values.mean():.3f} ± {values.std(ddof=1):.3f}" if len(values) > 1 else f"{values.mean():.3f} ± n/a"

    table = []
    for r, frame in finals.items():
        for algorithm in (a for a in ALGORITHMS if a in frame.index.get_level_values("algorithm")):
            rows = frame.xs(algorithm, level="algorithm")
            common = rows["allocation"].mode().iloc[0]
            table.append({"taught by": TEACHER[r], "learner": algorithm,
                          "first 5 % of episodes": f"{stats[r][algorithm].early:.3f}",
                          "in the episodes": spread(rows["sumo"]), "placed afresh": spread(rows["placed"]),
                          "model G/G*": f"{rows['model'].mean():.3f}",
                          "throughput, veh·km/h": f"{rows['throughput'].mean():.0f}",
                          "most common final allocation": f"{common} ({(rows['allocation'] == common).sum()}/{len(rows)})"})
    lines += ["**Final scores** (mean ± σ over seeds; \"first 5 % of episodes\" is SUMO's score at the start, "
              "where the learners' Q-tables are still zero):", "", markdown_table(pd.DataFrame(table)), ""]
    lines += ["**The seed's claims on SUMO's objective** (rule 2's on both scores, the score in the episodes "
              "primary, each with QUICR's learned test on its score in the episodes; the Tragedy by rule 4, its fall "
              "from the start beside it; rules of the Scope, paired by seed; per_driver is this project's extension "
              "and is compared below, not judged):", "",
              markdown_table(claims.drop(columns=[c for c in HIDDEN if c in claims])), "",
              *[line for r in learning if stats[r] for line in
                (curves.budget_line({a: stats[r][a] for a in ALGORITHMS if a in stats[r]},
                                    f", SUMO's score in the episodes, taught by {TEACHER[r]}"), "")],
              primary_note(stats, finals, claims), "",
              "**Does QUICR's counterfactual help on SUMO's own objective?** "
              + answer(claims), ""]
    paired = pd.DataFrame([row for r, frame in finals.items() for row in paired_rows(frame, r)])
    smallest = int(paired["n"].min()) if not paired.empty else 0
    floor = f"; {p_floor(smallest)}" if smallest > 0 else ""
    lines += [f"**Every comparison, paired by seed** (QUICR − rival; 95 % bootstrap CI; sign-flip p{floor}). "
              "The throughput rows are the same score unnormalised:", "", markdown_table(paired), ""]
    sources = pd.DataFrame(source_rows(finals))
    if not sources.empty:
        lines += ["**Taught by SUMO against taught by the model** (SUMO's score in the episodes; same learner, "
                  "same seeds):", "", markdown_table(sources), ""]
    plot_curves = _fig_curves(learning)
    plots.save(plot_curves, figures / "freeway_curves.png", dpi=dpi)
    plot_finals = _fig_finals(finals)
    plots.save(plot_finals, figures / "freeway_finals.png", dpi=dpi)
    window = plots.default_window(max(episodes_run.values()))
    lines += [
        "![SUMO's score over the episodes](figures/freeway_curves.png)", "",
        f"*SUMO's throughput over the settled interval / best measured, mean ± σ over seeds of a trailing mean "
        f"over {window} episodes; one panel per teacher; dotted: episode 0, the one random episode every learner "
        "starts from (all Q-tables zero), the start the Tragedy rows measure Local Q's fall from.*", "",
        "![Final scores per seed](figures/freeway_finals.png)", "",
        "*Each seed's final score in the episodes (circles) and its final allocation placed afresh (squares); "
        "the bar is the mean.*", "",
    ]
    refusal = larger_refusal(500)
    larger = larger or ["#### 500 drivers, described only", "", "Not run.", ""]
    if refusal:
        larger = [*larger[:2], f"(The shipped `sumo_freeway` refuses `--drivers 500`: \"{refusal}\". This part loads "
                  "the same file with the 500-driver calibration: `analysis/freeway_larger.py`.)", "", *larger[2:]]
    lines += larger
    lines.append(END)
    return "\n".join(lines) + "\n"


def report_section(out: Path, quick: bool, workers: int | None) -> str:
    """The section as ``python -m analysis`` includes it: the full (or quick) budget, data in ``out/data/freeway``."""
    budget = QUICK if quick else FULL
    data = out / "data" / "freeway"
    return _section(budget, data, out / "figures", workers, quick)


def larger_data(data: Path) -> Path:
    """The 500-driver part's results folder, beside the 50-driver study's ``data``."""
    from analysis import freeway_larger

    return data.parent / f"{data.name}{freeway_larger.LARGER}"


def _section(budget: Budget, data: Path, figures: Path, workers: int | None, quick: bool,
             compute: bool = True) -> str:
    learning = run_learning(budget, data, workers, compute=compute, scenario=scenario_for)
    allocations = [tuple(int(x) for x in row) for _, (e, _, _) in learning.items()
                   for row in final_allocations(e).to_numpy()]
    if not learning:
        raise SystemExit(f"freeway study: no finished run in {data}; run without --finished-only first")
    judged = sumo_judgements(next(iter(learning.values()))[1], allocations)
    if quick:
        larger = ["#### 500 drivers, described only", "", "Not run with `--quick`.", ""]
    else:
        from analysis import freeway_larger

        larger = freeway_larger.part(larger_data(data), workers, compute=compute)
    section = write_section(learning, judged, budget, figures, quick, larger)
    (data / "freeway_section.md").write_text(section, encoding="utf-8")
    return section


def insert(report: Path, section: str) -> None:
    """Put ``section`` into ``report`` as the report builder would (``python -m analysis --only freeway``):
    in its place among the sections, replacing an earlier one, with the time it was generated."""
    from datetime import datetime, timezone

    from analysis.make_report import assemble

    stamp = f"*Section `freeway` generated by `python -m analysis.freeway_study` on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC.*"
    existing = report.read_text(encoding="utf-8") if report.exists() else ""
    report.write_text(assemble(existing, {"freeway": section + "\n" + stamp + "\n"}), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.freeway_study", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny budget; writes the section to DATA only")
    parser.add_argument("--out", type=Path, default=ROOT / "analysis", help="folder of REPORT.md and figures/")
    parser.add_argument("--data", type=Path, default=None, help="results folder (default: OUT/data/freeway)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes for the learning runs")
    parser.add_argument("--learning-only", action="store_true", help="run (or resume) the learning runs and stop")
    parser.add_argument("--finished-only", action="store_true",
                        help="run nothing more: write the section from the runs already finished in DATA")
    args = parser.parse_args(argv)
    budget = QUICK if args.quick else FULL
    data = args.data or args.out / "data" / "freeway"
    if args.learning_only:
        run_learning(budget, data, args.workers, scenario=scenario_for)
        return 0
    started = time.perf_counter()
    section = _section(budget, data, args.out / "figures", args.workers, args.quick, compute=not args.finished_only)
    if not args.quick:
        insert(args.out / "REPORT.md", section)
        # As the report builder records every section's time; the folders too, since --data may lie outside
        # OUT/data, where the study times (appendix A.3) would not find them.
        record_time(args.out, "freeway", time.perf_counter() - started, data=(data, larger_data(data)))
        print(f"freeway study: inserted into {args.out / 'REPORT.md'}", file=sys.stderr)
    print(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
