"""The report's grid-world section (seed Sec. 4, Figs. 2-7), runnable on its own.

    python -m analysis --only gridworld           # full budgets; replaces section 8 of analysis/REPORT.md
    python -m analysis --only gridworld --quick   # minutes; into analysis/quick/REPORT.md

Studies are the shipped ``grid_*`` scenarios (quick mode shrinks them). Every
verdict follows the rule written next to its claim below, and the report's rule 1
(``curves.enough``: at least ten seeds). Two learners of one study share their
seeds' random streams, so they are compared seed by seed
(:func:`quicr_traffic.stats.paired_comparison`: bootstrap CI and sign-flip p);
one learner at two sizes is compared by a 95 % Welch interval.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd

from analysis import curves
from quicr_traffic import plots
from quicr_traffic import scenario as scenario_io
from quicr_traffic.gridworld import GridProblem, brute_force_optimum
from quicr_traffic.learners import train_grid
from quicr_traffic.plots import LABELS
from analysis.canvas import pyplot as _pyplot
from quicr_traffic.scenario import DriversSection, Scenario, to_toml

HEADING = "## 8. The grid world (seed Sec. 4, Figs. 2–7)"
KEYS = ("grid_edge_40", "grid_random_40", "grid_edge_scaling", "grid_random_scaling")
ALGORITHMS = ("q", "local", "quicr", "dl")
#: Fraction of episodes that make "early" (the seed's "at first") and "final".
EARLY, FINAL = 0.05, 0.10


def grid_studies(quick: bool) -> dict[str, Scenario]:
    """The grid-world studies by key: the shipped scenarios, shrunk in quick mode."""
    specs = {key: scenario_io.builtin(key) for key in KEYS}
    if not quick:
        return specs
    small = {}
    for key, s in specs.items():
        scaling = "scaling" in key
        s = replace(s, learning=replace(s.learning, seeds=2 if scaling else 3, episodes=200 if scaling else 400))
        small[key] = replace(s, drivers=DriversSection((40, 100))) if scaling else s
    return small


# --------------------------------------------------------------------------- statistics


def per_seed(episodes: pd.DataFrame, algorithm: str, start: float, stop: float, drivers: int | None = None) -> np.ndarray:
    """Each seed's mean performance over the fraction ``[start, stop)`` of the episodes."""
    rows = episodes[episodes["algorithm"] == algorithm]
    if drivers is not None:
        rows = rows[rows["drivers"] == drivers]
    n = int(rows["episode"].max()) + 1
    lo, hi = int(start * n), max(int(start * n) + 1, int(stop * n))
    window = rows[(rows["episode"] >= lo) & (rows["episode"] < hi)]
    return window.groupby("seed")["performance"].mean().to_numpy()


def welch_ci(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """Mean of ``a`` minus mean of ``b`` and its 95 % Welch interval."""
    diff = float(a.mean() - b.mean())
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    if se == 0:
        return diff, diff, diff
    dof = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    half = t975(dof) * se
    return diff, diff - half, diff + half


def t975(dof: float) -> float:
    """The 97.5 % quantile of Student's t, by its Cornish-Fisher expansion (within 0.2 % for dof >= 3)."""
    z = 1.959963984540054
    return (z + (z**3 + z) / (4 * dof) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * dof**2)
            + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * dof**3))


def paired(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float, float, int]:
    """``a − b`` over paired seeds: (difference, CI low, CI high, sign-flip p, n) (:func:`curves.compare`)."""
    c = curves.compare(a, b)
    return c.difference, c.ci[0], c.ci[1], c.p_value, c.n


def ci_text(name_a: str, name_b: str, ci: tuple) -> str:
    """A difference and its interval; paired ones (:func:`paired`) also give p and n."""
    diff, lo, hi = ci[:3]
    text = f"{name_a} − {name_b} = {diff:+.3f} [{lo:+.3f}, {hi:+.3f}]"
    return text + (f" (p = {ci[3]:.2g}, n = {ci[4]})" if len(ci) == 5 else "")


def above(ci: tuple[float, float, float]) -> bool:
    """The interval lies above 0."""
    return ci[1] > 0


def verdict(ok: bool, partly: bool = False) -> str:
    # The seed has no figure data: a verdict says whether its sentence holds (the report's words, curves.word).
    return curves.word(ok, partly)


# --------------------------------------------------------------------------- figures


def token_maps(problems: dict[str, GridProblem]):
    """The token values of each distribution (seed Figs. 2 and 5)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(problems), figsize=(4.6 * len(problems), 4.0), squeeze=False)
    for ax, (name, p) in zip(axes[0], problems.items()):
        image = ax.imshow(p.token_values.reshape(p.side, p.side), origin="lower", cmap="viridis", vmin=0, vmax=1)
        ax.plot([p.side // 2], [p.side // 2], marker="x", color="white", ms=9, mew=2)
        ax.set_title(f"{name} tokens, {p.side}×{p.side} (× = start)")
    fig.colorbar(image, ax=axes[0].tolist(), label="token value")
    return fig


def visit_maps(problems: dict[str, GridProblem], visits: dict[tuple[str, str], np.ndarray], algorithms: tuple[str, ...]):
    """Share of agent-steps on each square, one row per distribution, one column per learner."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(problems), len(algorithms), figsize=(4.0 * len(algorithms), 3.7 * len(problems)),
                             squeeze=False)
    for row, (name, p) in zip(axes, problems.items()):
        vmax = max(float(visits[(name, a)].max() / visits[(name, a)].sum()) for a in algorithms)
        for ax, algorithm in zip(row, algorithms):
            share = visits[(name, algorithm)] / visits[(name, algorithm)].sum()
            image = ax.imshow(share.reshape(p.side, p.side), origin="lower", cmap="magma", vmin=0, vmax=vmax)
            ax.set_title(f"{name}: {LABELS[algorithm]}")
        fig.colorbar(image, ax=row.tolist(), label="share of agent-steps")
    return fig


# --------------------------------------------------------------------------- the section


def value_underfoot(p: GridProblem, visits: np.ndarray) -> float:
    """Mean token value of the squares the agents stand on (visit-weighted, observed or not).

    High when the agents crowd onto the valuable squares, as the seed says local
    Q does; a learner that spreads out to observe more tokens stands on cheaper ones.
    """
    return float(visits @ p.token_values / visits.sum())


def section(report, data: dict, specs: dict[str, Scenario], quick: bool) -> None:
    """Append section 8 to ``report`` (an ``analysis.text.Report``)."""
    edge, rand = specs["grid_edge_40"], specs["grid_random_40"]
    problems = {"Edge": edge.problem(40), "Random": rand.problem(40)}
    report.add(HEADING, "", GRID_NOTE, "")
    report.add(
        f"**Budget.** Figs. 3 and 6: {edge.learning.seeds} seeds × {edge.learning.episodes} episodes per learner "
        f"(40 agents, 20×20, T = 20; ε = {edge.learning.epsilon}, α = {edge.learning.alpha}). Figs. 4 and 7: "
        f"{specs['grid_edge_scaling'].learning.seeds} seeds × {specs['grid_edge_scaling'].learning.episodes} episodes "
        f"at {', '.join(str(n) for n in specs['grid_edge_scaling'].drivers.count)} agents. \"early\" is each seed's mean "
        f"over the first {EARLY:.0%} of episodes, \"final\" over the last {FINAL:.0%}; brackets are 95 % "
        "intervals: paired over seeds (bootstrap, with the sign-flip p and n) between learners of one study, Welch "
        "between sizes.", "",
    )
    report.add("### 8.1 The domain and its normaliser", "")
    report.figure(token_maps(problems), "grid_tokens.png",
                  "Token values of the Edge (seed Fig. 2) and Random (Fig. 5) distributions, 40 agents")
    rows = []
    for side, agents, horizon in ((3, 1, 4), (3, 2, 2), (3, 2, 3), (4, 2, 3), (3, 3, 2)):
        for dist in ("edge", "random"):
            p = GridProblem.build(dist, side, agents, horizon, token_seed=1)
            best, bound = brute_force_optimum(p), p.upper_bound()
            rows.append({"grid": f"{side}×{side}", "agents": agents, "T": horizon, "tokens": dist,
                         "brute-force optimum": best, "bound": bound, "optimum / bound": best / bound})
    report.add("The bound against the true optimum by brute force over all 4^(nT) joint action sequences "
               "(tests/test_gridworld.py asserts bound ≥ optimum on these and on random 4×4 grids):", "")
    report.table(pd.DataFrame(rows))
    best_rows = []
    for key in ("grid_edge_40", "grid_random_40"):
        episodes, _ = data[key]
        best_rows.append({"study": key, "bound (total token value)": float(episodes["optimum"].iloc[0]),
                          "best single episode, any learner": float(episodes["performance"].max()),
                          "best final (learner)": max((float(per_seed(episodes, a, 1 - FINAL, 1).mean()), a)
                                                      for a in ALGORITHMS)})
    report.add("How far the learners get from the bound (performance 1.0 = the bound):", "")
    report.table(pd.DataFrame([{**r, "best final (learner)": f"{r['best final (learner)'][0]:.3f} "
                                f"({r['best final (learner)'][1]})"} for r in best_rows]))

    report.add("Why the state includes the step (an ablation, Edge tokens, 40 agents, "
               f"{2 if quick else 3} seeds × {500 if quick else 2000} episodes, `train_grid(..., observe_time=...)`):", "")
    report.table(state_ablation(problems["Edge"], edge, seeds=2 if quick else 3, episodes=500 if quick else 2000))

    visits = {}
    visit_seeds = 2 if quick else 3
    for name, s in (("Edge", edge), ("Random", rand)):
        for algorithm in ("local", "quicr"):
            result = train_grid(problems[name], algorithm, s.learning.episodes, seed=s.learning.seed,
                                trials=visit_seeds, config=s.learning_config(),
                                visit_episodes=max(1, s.learning.episodes // 10))
            visits[(name, algorithm)] = result.visits.sum(axis=0)

    for number, (key, name, fig) in enumerate((("grid_edge_40", "Edge", 3), ("grid_random_40", "Random", 6)), start=2):
        episodes, summary = data[key]
        s = specs[key]
        report.add(f"### 8.{number} Seed Fig. {fig}: 40 agents, {name} tokens", "")
        report.figure(plots.learning_curves(episodes, title=f"Grid world, {name} tokens, 40 agents"),
                      f"{key}_curves.png",
                      f"{name} tokens, 40 agents: performance G / bound vs episode, mean ± σ over {s.learning.seeds} seeds")
        early = {a: per_seed(episodes, a, 0, EARLY) for a in ALGORITHMS}
        final = {a: per_seed(episodes, a, 1 - FINAL, 1) for a in ALGORITHMS}
        report.table(pd.DataFrame([{
            "algorithm": a, "early": f"{early[a].mean():.3f} ± {early[a].std(ddof=1):.3f}",
            "final": f"{final[a].mean():.3f} ± {final[a].std(ddof=1):.3f}",
            "token value underfoot": (f"{value_underfoot(problems[name], visits[(name, a)]):.3f}"
                                      if (name, a) in visits else "—"),
        } for a in ALGORITHMS]))
        report.add(f"(Token value underfoot: the mean value of the squares the agents stand on, whether observed or "
                   f"not; {visit_seeds} further seeds of local Q and QUICR, last 10 % of episodes.)", "")
        first = {a: per_seed(episodes, a, 0, 0.01) for a in ALGORITHMS}
        claims_table(report, fig_claims(name, early, final, problems[name], visits, first), s, key)

    report.add("### 8.4 Congregation: where the agents spend their steps", "")
    report.figure(visit_maps(problems, visits, ("local", "quicr")), "grid_visits.png",
                  f"Share of agent-steps on each square, last 10 % of {edge.learning.episodes} episodes, "
                  f"{visit_seeds} seeds: local Q crowds the valuable squares, QUICR spreads out")

    for number, (key, name, fig) in enumerate((("grid_edge_scaling", "Edge", 4), ("grid_random_scaling", "Random", 7)),
                                              start=5):
        episodes, summary = data[key]
        s = specs[key]
        report.add(f"### 8.{number} Seed Fig. {fig}: scaling, {name} tokens", "")
        report.figure(plots.scaling(summary, title=f"Grid world scaling, {name} tokens"), f"{key}_scaling.png",
                      f"{name} tokens: final performance vs agents (grid and T scaled), mean ± σ over {s.learning.seeds} seeds")
        counts = sorted(s.drivers.count)
        table = []
        for n in counts:
            p = s.problem(n)
            row = {"agents": n, "grid": f"{p.side}×{p.side}", "T": p.horizon}
            for a in ALGORITHMS:
                row[a] = float(per_seed(episodes, a, 1 - FINAL, 1, n).mean())
            row["start (first 1 %, all)"] = float(np.mean([per_seed(episodes, a, 0, 0.01, n).mean() for a in ALGORITHMS]))
            table.append(row)
        table = pd.DataFrame(table)
        report.table(table)
        claims_table(report, scaling_claims(episodes, table, counts, name), s, key)
    report.add("<details><summary>grid-world studies</summary>", "")
    for key, s in specs.items():
        report.add(f"{key}:", "", "```toml", to_toml(s).strip(), "```", "")
    report.add("</details>", "")


def state_ablation(p: GridProblem, s: Scenario, *, seeds: int, episodes: int) -> pd.DataFrame:
    """First 1 % and last 10 % of episodes with the state (step, square) and with the square alone."""
    rows = []
    for algorithm in ALGORITHMS:
        row = {"algorithm": algorithm}
        for timed, label in ((True, "(step, square)"), (False, "square alone")):
            perf = train_grid(p, algorithm, episodes, seed=s.learning.seed, trials=seeds, config=s.learning_config(),
                              observe_time=timed).performance
            row[f"{label}: first 1 %"] = float(perf[:, : max(1, episodes // 100)].mean())
            row[f"{label}: last 10 %"] = float(perf[:, -episodes // 10:].mean())
        rows.append(row)
    return pd.DataFrame(rows)


def claims_table(report, claims: list[tuple[str, str, str]], s: Scenario, key: str) -> None:
    """The claims, each verdict withdrawn where the study is below rule 1 (``curves.enough``)."""
    full = scenario_io.builtin(key).learning.episodes
    if not curves.enough(s.learning.seeds, s.learning.episodes, full):
        report.add(f"Rule 1: {s.learning.seeds} seeds × {s.learning.episodes} episodes is below {curves.MIN_SEEDS} seeds "
                   f"× {full} episodes, so these claims get **no verdict**; the numbers are descriptive.", "")
        claims = [(claim, measured, curves.NO_VERDICT) for claim, measured, _ in claims]
    report.table(pd.DataFrame(claims, columns=["seed's claim", "measured here", "verdict"]))


def fig_claims(name: str, early: dict, final: dict, p: GridProblem, visits: dict,
               first: dict) -> list[tuple[str, str, str]]:
    """The seed's claims on Figs. 3 and 6, each with its rule."""
    quicr_local = paired(final["quicr"], final["local"])
    q_local = paired(final["q"], final["local"])
    crowd_local, crowd_quicr = value_underfoot(p, visits[(name, "local")]), value_underfoot(p, visits[(name, "quicr")])
    others = [a for a in ALGORITHMS if a != "quicr"]
    runner_up = max(others, key=lambda a: final[a].mean())
    best = paired(final["quicr"], final[runner_up])
    dl_early, dl_final = paired(early["dl"], early["quicr"]), paired(final["quicr"], final["dl"])
    dl_first = paired(first["dl"], first["quicr"])
    fastest = max(ALGORITHMS, key=lambda a: first[a].mean())
    q_quicr = paired(final["quicr"], final["q"])
    claims = [
        # Rule: local ends below QUICR (interval above 0) and stands on more valuable squares than QUICR.
        ("Local Q is poor: all agents go for the valuable tokens",
         f"{ci_text('QUICR', 'local', quicr_local)}; token value underfoot: local {crowd_local:.3f}, "
         f"QUICR {crowd_quicr:.3f}",
         verdict(above(quicr_local) and crowd_local > crowd_quicr, partly=above(quicr_local) or crowd_local > crowd_quicr)),
        # Rule: Q ends below QUICR (interval above 0).
        ("Q performs poorly (little influence on its reward)", ci_text("QUICR", "Q", q_quicr), verdict(above(q_quicr))),
    ]
    if name == "Edge":
        # Rule: Q's final above local's final (interval above 0).
        claims.append(("Q eventually outperforms local Q", ci_text("Q", "local", q_local), verdict(above(q_local))))
    else:
        # Rule: Q's final below local's (the interval of Q − local below 0).
        claims.append(("Q does even worse than local Q", ci_text("Q", "local", q_local), verdict(q_local[2] < 0)))
    claims += [
        # Rule: QUICR's final is the highest, its interval over the runner-up above 0 (partly: highest mean only).
        ("QUICR learns quickly and ends highest",
         f"{ci_text('QUICR', runner_up, best)} (runner-up {runner_up}); QUICR early {early['quicr'].mean():.3f}",
         verdict(above(best), partly=best[0] > 0)),
        # Rule: DL's early window above QUICR's and its final below QUICR's (both intervals); partly: one of them.
        ("DL is better than QUICR at first, then stagnates below it",
         f"early {ci_text('DL', 'QUICR', dl_early)} (first 1 %: {dl_first[0]:+.3f}; fastest there: {fastest}); "
         f"final {ci_text('QUICR', 'DL', dl_final)}",
         verdict(above(dl_early) and above(dl_final), partly=above(dl_early) or above(dl_final))),
    ]
    return claims


def scaling_claims(episodes: pd.DataFrame, table: pd.DataFrame, counts: list[int], name: str) -> list[tuple[str, str, str]]:
    """The seed's claims on Figs. 4 and 7, each with its rule."""
    small, large = counts[0], counts[-1]
    q_small, q_large = per_seed(episodes, "q", 1 - FINAL, 1, small), per_seed(episodes, "q", 1 - FINAL, 1, large)
    qu_small, qu_large = per_seed(episodes, "quicr", 1 - FINAL, 1, small), per_seed(episodes, "quicr", 1 - FINAL, 1, large)
    q_drop = welch_ci(q_small, q_large)
    quicr_ratio = qu_large.mean() / qu_small.mean()
    wins = all(table.loc[i, "quicr"] > max(table.loc[i, "q"], table.loc[i, "local"]) for i in table.index)
    gains = {a: (table[a] - table["start (first 1 %, all)"]).to_numpy() for a in ("q", "local")}
    claims = [
        # Rule: Q's final at the largest size below its final at 40 agents (interval of the drop above 0).
        ("Q deteriorates as agents are added", f"Q at {small}: {q_small.mean():.3f}, at {large}: {q_large.mean():.3f}; "
         f"{ci_text(f'Q@{small}', f'Q@{large}', q_drop)}", verdict(above(q_drop))),
        # Rule: QUICR keeps at least 80 % of its 40-agent final at the largest size, and beats Q and local at every size.
        ("QUICR is not strongly affected by scale and outperforms local and Q",
         f"QUICR at {large} / at {small} = {quicr_ratio:.2f}; QUICR above Q and local at every size: {'yes' if wins else 'no'}",
         verdict(quicr_ratio >= 0.8 and wins, partly=wins)),
    ]
    if name == "Edge":
        # Rule: at every size, Q and local end within 0.1 of the learners' shared starting level.
        barely = all(abs(g) < 0.1 for a in gains for g in gains[a])
        claims.append(("Q and local Q perform barely above random at every size",
                       "gain over the start: " + "; ".join(f"{a} " + ", ".join(f"{g:+.3f}" for g in gains[a]) for a in gains),
                       verdict(barely, partly=all(abs(g) < 0.1 for g in gains["q"]))))
    return claims


GRID_NOTE = (
    "The domain as built in `quicr_traffic/gridworld.py` (its docstring is the full definition): all agents start on "
    "the centre square; four moves, action 0 = right; a move off the grid stays put; after each step an agent observes "
    "its square's token, which pays its value only the first time anyone observes it in the episode, once however "
    "many observe it at that step. The state is (step, square): with undiscounted returns to a fixed final step the "
    "value of a square depends on the time left, and with the square alone the bootstrapped values of neighbouring "
    "squares feed each other (undiscounted, nothing pays on a revisit), so agents learn to shuttle; the ablation in "
    "8.1 measures it (`observe_time = false` in a scenario's [grid] runs that variant). QUICR's counterfactual removes the agent at the current step only "
    "(the absorbing state observes nothing); DL's puts it on the square right of its previous one. A consequence of "
    "first-observation pay: two agents reaching a new token together get nothing under QUICR, both get it in full "
    "under local Q. Performance is G divided by an upper bound: the best assignment of distinct tokens to the n·T "
    "(agent, step) slots with a square at distance d only observable from step d on, solved exactly by the greedy "
    "rule on its transversal matroid; in the seed's settings it equals the total token value."
)


def insert_section(report_text: str, section_text: str) -> str:
    """``report_text`` with its grid-world section replaced, or inserted before the appendix."""
    lines = report_text.splitlines()
    if HEADING in lines:
        start = lines.index(HEADING)
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
        lines = lines[:start] + section_text.rstrip("\n").splitlines() + [""] + lines[end:]
    else:
        at = next((i for i, line in enumerate(lines) if line.startswith("## Appendix")), len(lines))
        lines = lines[:at] + section_text.rstrip("\n").splitlines() + [""] + lines[at:]
    return "\n".join(lines) + "\n"
