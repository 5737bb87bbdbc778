"""Report section ``alignment`` (numbered in analysis/outline.py): alignment and sensitivity with intervals over seeds, through time, the seed's Fig. 1, and on SUMO."""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import curves, figures
from analysis.outline import number, title
from analysis.seed_figures import ALGORITHMS
from analysis.text import Context, Report
from quicr_traffic.scenario import Scenario


ALIGNMENT_NOTE = (
    "States are sampled from learned trajectories (the last episodes of trained policies; on SUMO, the lanes SUMO "
    "produced). A deviation changes one driver's action at one random step and replays its later actions on the "
    "abstract dynamics. **Alignment** is the fraction of deviations (with ΔG ≠ 0) where the driver's own reward "
    "changes with the sign of ΔG; **sensitivity** is the mean |Δ reward| from the driver's own deviation over the "
    "mean |Δ reward| when all other drivers deviate once.\n\n"
    "**QUICR's alignment of 1.000 is an identity here, not a measurement.** Only the last step pays, and QUICR's "
    "reward is d_i = G(k) − G(k − e_i): the second term does not contain driver i, so any change of driver i alone "
    "changes d_i by exactly ΔG. The same holds for Q (its reward is G), and for DL *within the last step*: a deviation "
    "there leaves DL's counterfactual road (the road the driver held before that step) as it was, so it too changes "
    "dl_i by exactly ΔG, and DL's 1.000 in that column is implied. What is measured, not implied, is the alignment of "
    "local, DL's over the earlier steps, all sensitivities, and how alignment depends on the step of the deviation "
    "(alignment through time)."
)


def _write_alignment(report: Report, specs: dict[str, Scenario], quick: bool) -> None:
    """Alignment and sensitivity with CIs over seeds, through time, and the seed's Fig. 1."""
    from quicr_traffic import alignment
    from quicr_traffic.stats import bootstrap_ci, paired_comparison

    s = specs["abstract_50"]
    n = int(s.drivers.count[0])
    problem = s.problem(n)
    seeds = 3 if quick else 10
    episodes = 300 if quick else s.learning.episodes
    per_seed = 10 if quick else 40
    rng = np.random.default_rng(1)
    rows, steps = [], []
    for policy in ALGORITHMS:
        sample = alignment.sample_learned_episodes(problem, policy, episodes=episodes, seeds=seeds,
                                                   samples=per_seed * seeds, config=s.learning_config())
        for seed in range(seeds):
            mask = sample.trial == seed
            roads, actions = sample.roads[mask], sample.actions[mask]
            own = alignment.draw_deviations(actions, problem.actions, rng)
            others = alignment.draw_deviations(actions, problem.actions, rng)
            fx = alignment.deviation_effects(roads, actions, problem, own, others)
            rows.append(alignment.summarize(fx).assign(policy=policy, seed=seed))
            steps.append(alignment.alignment_by_step(fx, own.step).assign(policy=policy, seed=seed))
    measured = pd.concat(rows, ignore_index=True)
    by_step = pd.concat(steps, ignore_index=True)

    def ci_text(values: np.ndarray) -> str:
        values = values[np.isfinite(values)]
        if values.size < 2:
            return "—"
        lo, hi = bootstrap_ci(values)
        return f"{values.mean():.3f} [{lo:.3f}, {hi:.3f}]"

    table = []
    for (policy, scheme), g in measured.groupby(["policy", "scheme"], sort=False):
        table.append({"policy (trained by)": policy, "scheme": scheme,
                      "alignment [95 % CI]": ci_text(g["alignment"].to_numpy()),
                      "within the last step": ci_text(g["alignment_last_step"].to_numpy()),
                      "sensitivity [95 % CI]": ci_text(g["sensitivity"].to_numpy())})
    report.add(f"Abstract model, {n} drivers: {seeds} seeds × {episodes} training episodes per policy, {per_seed} "
               "sampled episodes per seed, one own and one others' deviation per (episode, driver); intervals are 95 % "
               "percentile bootstrap CIs over seeds (the seed is the unit).", "")
    report.table(pd.DataFrame(table))

    own_rows, contrasts = [], {}
    for policy in ("quicr", "dl"):
        mine = measured[measured["policy"] == policy]
        dl = mine[mine["scheme"] == "dl"].sort_values("seed")["sensitivity"].to_numpy()
        qu = mine[mine["scheme"] == "quicr"].sort_values("seed")["sensitivity"].to_numpy()
        contrasts[policy] = paired_comparison(dl, qu)
        own_rows.append({"states of": policy, "DL sensitivity": ci_text(dl), "QUICR sensitivity": ci_text(qu),
                         "DL − QUICR (paired by seed)": contrasts[policy].text()})
    dl_own = measured[(measured["policy"] == "dl") & (measured["scheme"] == "dl")]["sensitivity"].to_numpy()
    qu_own = measured[(measured["policy"] == "quicr") & (measured["scheme"] == "quicr")]["sensitivity"].to_numpy()
    report.add("**DL against QUICR sensitivity.** The comparison depends on whose states are sampled, so both are "
               "shown, and each learner under its *own* policy:", "")
    report.table(pd.DataFrame(own_rows))
    report.add(f"Each under its own policy: DL {ci_text(dl_own)} on DL's states, QUICR {ci_text(qu_own)} on QUICR's "
               "(different states: not paired).", "")
    on_quicr, on_dl = contrasts["quicr"], contrasts["dl"]
    report.add("**Not judged here: the seed's \"dl_t … even more sensitive to the agent's actions than the d "
               "reward\"** (its Sec. 4.2). The seed gives that sentence as the reason for the grid world's Fig. 3, so "
               f"its verdict rows are the grid world's ({number('gridworld', 7)}, where the sensitivities are measured "
               "on Fig. 3's problem). Measured here, in the traffic model, the answer depends on whose states "
               f"are sampled: DL − QUICR = {on_quicr.difference:+.3f} (p = {on_quicr.p_value:.2g}) on QUICR's states and "
               f"{on_dl.difference:+.3f} (p = {on_dl.p_value:.2g}) on DL's.", "")

    pooled = by_step.groupby(["scheme", "step"], sort=False).apply(
        lambda g: pd.Series({"alignment": np.average(g["alignment"].fillna(0), weights=g["samples"]) if g["samples"].sum() else np.nan,
                             "samples": g["samples"].sum()}), include_groups=False).reset_index()
    report.figure(figures.alignment_through_time(pooled, problem.horizon), "alignment_through_time.png",
                  "Alignment through time: fraction of deviations at step t whose reward change has the sign of ΔG, per "
                  f"scheme, pooled over the four learned policies and {seeds} seeds each (abstract, {n} drivers, T = "
                  f"{problem.horizon}); a deviation at t < T − 1 changes the final road through the later steps")
    wide = pooled.pivot(index="step", columns="scheme", values="alignment").reset_index()
    wide["step"] = wide["step"].astype(float)
    report.table(wide[["step"] + [c for c in ("global", "local", "quicr", "dl") if c in wide.columns]])
    report.add(through_time_reading(pooled), "")

    fig1 = alignment.figure1_example()
    report.add("**A constructed instance of the seed's Fig. 1.** The figure gives no numbers; "
               "`quicr_traffic.alignment.figure1_example` builds the two-step, two-action tree on the reward layer with "
               "leaf rewards G = 10, 8, 5, 0, chosen so that the caption's statements hold (action 0 is \"right\", as "
               "in the seed), and `tests/test_alignment.py::test_figure1_example_exactly` asserts every statement of "
               "the caption. It is an existence check, nothing more (such a tree exists on this reward layer): its "
               "rewards were picked to satisfy the caption, so it is no reproduction of the seed's figure, and no "
               "evidence that the caption's situation is common. "
               + ("With one agent, the world without it pays 0, so d equals G at every leaf by construction: that d "
                  "keeps G's ranking is trivial here, and the example's content is that dl, whose counterfactual is "
                  "another leaf, does not:" if bool((fig1["d"] == fig1["G"]).all()) else
                  "d differs from G at some leaf, so d's ranking is a property of this tree:"), "")
    report.table(fig1.rename(columns={"first_step_value_G": "Q(first move) under G", "first_step_value_d": "… under d",
                                      "first_step_value_dl": "… under dl"}))
    report.figure(figures.figure1_tree(fig1), "figure1_example.png",
                  "A constructed instance of seed Fig. 1 (leaf rewards chosen to satisfy its caption): G, d (QUICR) and dl at the four leaves of the two-step tree; dotted: the dl "
                  "counterfactual (the leaf \"right\" reaches from the same node). G and d (equal here: one agent) are maximised "
                  "by left, left; dl by right, left")

    sumo_episodes, sumo_kept = (10, 5) if quick else (300, 100)
    sumo = sumo_learned_episodes(specs["sumo_50"], episodes=sumo_episodes, keep=sumo_kept)
    srows = []
    for policy, sample in sumo.items():
        t = alignment.measure(specs["sumo_50"].problem(n), sample, rng)
        srows.append(t.assign(policy=policy))
    sumo_table = pd.concat(srows, ignore_index=True)
    report.add(f"SUMO highway, {n} drivers, one seed × {sumo_episodes} episodes per policy, its last "
               f"{sumo_kept} episodes (one seed: no interval):", "")
    report.table(sumo_table[["policy", "scheme", "alignment", "alignment_samples", "alignment_last_step", "sensitivity"]])


def sumo_learned_episodes(s: Scenario, *, episodes: int, keep: int) -> dict:
    """Roads and actions of the last ``keep`` of ``episodes`` SUMO episodes, per algorithm (seed 0)."""
    from quicr_traffic.scenario import with_overrides
    from quicr_traffic.sumo.training import run_sumo

    s = with_overrides(s, episodes=episodes)
    n = int(s.drivers.count[0])
    out = {}
    for algorithm in ALGORITHMS:
        roads, actions = [], []

        def collect(e, played, roads=roads, actions=actions):
            if e >= episodes - keep:
                roads.append(played.roads)
                actions.append(played.actions)

        run_sumo(s, algorithm, n, 0, on_episode=collect)
        out[algorithm] = (np.stack(roads), np.stack(actions))
    return out


#: "Aligned" in the reading below (the rules' line, shared with the grid world's part 2.7).
ALIGNED = curves.ALIGNED


def through_time_reading(pooled: pd.DataFrame) -> str:
    """DL's and local's alignment at the last step and before it, said as the numbers say it (``ALIGNED``)."""
    parts = []
    for scheme, name in (("dl", "DL"), ("local", "Local")):
        steps = pooled[pooled["scheme"] == scheme].set_index("step")["alignment"].sort_index()
        if steps.size < 2:
            continue
        last, before = float(steps.iloc[-1]), steps.iloc[:-1]
        span = f"{before.min():.3f}–{before.max():.3f}"
        if last >= ALIGNED and before.max() < ALIGNED:
            parts.append(f"{name} is aligned at the last step ({last:.3f}) and not before it ({span}): aligned within a "
                         "step, not through time, as seed Sec. 3.4 argues for DL.")
        elif last >= ALIGNED and before.min() >= ALIGNED:
            parts.append(f"{name} is aligned at every step ({span} before the last, {last:.3f} at it).")
        elif last < ALIGNED and before.max() < ALIGNED:
            parts.append(f"{name} is not aligned at any step ({span} before the last, {last:.3f} at it).")
        else:
            parts.append(f"{name}'s alignment is {span} before the last step and {last:.3f} at it.")
    return " ".join(parts) + f" (Aligned here: at least {ALIGNED} of the deviations agree in sign with ΔG.)"


def section(ctx: Context) -> str:
    """The alignment section: alignment and sensitivity, measured, and the seed's Fig. 1."""
    report = ctx.report()
    report.add(title("alignment", "Alignment and sensitivity, measured (seed Sec. 3.3–3.4, Fig. 1)"), "", ALIGNMENT_NOTE, "")
    _write_alignment(report, ctx.specs, ctx.args.quick)
    return report.text()
