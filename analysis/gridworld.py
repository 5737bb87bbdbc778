"""The report's grid-world section (seed Sec. 4, Figs. 2-7), runnable on its own.

    python -m analysis --only gridworld           # full budgets; replaces section 8 of analysis/REPORT.md
    python -m analysis --only gridworld --quick   # minutes; into analysis/quick/REPORT.md

Studies are the shipped ``grid_*`` scenarios and the budget test of Figs. 4 and 7
(:data:`LONG`: local Q and QUICR at the largest size for :data:`LONG_FACTOR` times the
budget; quick mode shrinks them all). Every verdict follows the rule written next to
its claim below, and the report's rule 1 (``curves.enough``: at least ten seeds and
the figure's budget, :data:`FIGURE_BUDGET`). Two learners of one study share their
seeds' random streams, so they are compared seed by seed
(:func:`quicr_traffic.stats.paired_comparison`: bootstrap CI and sign-flip p, rule 2
asks for both); one learner at two sizes is compared by a 95 % Welch interval.
Every figure draws the learners' start level and the exact level of uniformly random
agents (:func:`random_level`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np
import pandas as pd

from analysis import curves
from quicr_traffic import plots
from quicr_traffic import scenario as scenario_io
from quicr_traffic.gridworld import GridProblem, brute_force_optimum, transition_table
from quicr_traffic.learners import train_grid
from quicr_traffic.plots import LABELS
from analysis.canvas import pyplot as _pyplot
from quicr_traffic.scenario import DriversSection, Scenario, to_toml

HEADING = "## 8. The grid world (seed Sec. 4, Figs. 2–7)"
KEYS = ("grid_edge_40", "grid_random_40", "grid_edge_scaling", "grid_random_scaling")
ALGORITHMS = ("q", "local", "quicr", "dl")
#: Fraction of episodes that make "early" (the seed's "at first") and "final".
EARLY, FINAL = 0.05, 0.10
#: Rule 1's episode budget of each figure's study, fixed here rather than read from the scenario files
#: (the seed gives no budget for Figs. 4 and 7; 2,000 is this project's choice, and tests pin the scenarios to it).
FIGURE_BUDGET = {"grid_edge_40": 10_000, "grid_random_40": 10_000, "grid_edge_scaling": 2_000,
                 "grid_random_scaling": 2_000}
#: "Barely above random" (seed, Fig. 4): a final within this much of the uniformly random agents' level.
BARELY = 0.10
#: "Not strongly affected by scale" (seed, Figs. 4 and 7): at the largest size at least this share of the 40-agent final.
KEEPS = 0.80


#: The 40-agent study of each scaling figure: the same problem as its smallest size, run longer.
SMALL = {"grid_edge_scaling": "grid_edge_40", "grid_random_scaling": "grid_random_40"}
#: The budget test of Figs. 4 and 7 (is QUICR's fall with scale under-training?): local Q and QUICR at the
#: largest size, LONG_FACTOR times the figures' episode budget, as many seeds as the scaling study. A figure
#: left out of it gets the still-rising test only (``budget_test`` says what its long runs would cost).
LONG = {"grid_edge_scaling": "grid_edge_400_long", "grid_random_scaling": "grid_random_400_long"}
LONG_ALGORITHMS = ("local", "quicr")
LONG_FACTOR = 2


def long_study(s: Scenario, episodes: int) -> Scenario:
    """The scaling study ``s`` at its largest size only, local Q and QUICR, for ``episodes`` episodes."""
    return replace(s, name=f"{s.name}-{max(s.drivers.count)}-long", drivers=DriversSection((max(s.drivers.count),)),
                   learning=replace(s.learning, algorithms=LONG_ALGORITHMS, episodes=episodes))


def grid_studies(quick: bool) -> dict[str, Scenario]:
    """The grid-world studies by key: the shipped scenarios and the budget test, shrunk in quick mode."""
    specs = {key: scenario_io.builtin(key) for key in KEYS}
    if quick:
        small = {}
        for key, s in specs.items():
            scaling = "scaling" in key
            s = replace(s, learning=replace(s.learning, seeds=2 if scaling else 3, episodes=200 if scaling else 400))
            small[key] = replace(s, drivers=DriversSection((40, 100))) if scaling else s
        specs = small
    for key, long_key in LONG.items():
        s = specs[key]
        specs[long_key] = long_study(s, int(LONG_FACTOR * s.learning.episodes))
    return specs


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


def diff_text(ci: tuple) -> str:
    """A :func:`paired` difference in short: ``+0.094 [+0.088, +0.100], p = 0.002``."""
    return f"{ci[0]:+.3f} [{ci[1]:+.3f}, {ci[2]:+.3f}], p = {ci[3]:.2g}"


def above(ci: tuple) -> bool:
    """Rule 2 on a :func:`paired` tuple (interval above 0 and sign-flip p < 0.05); a Welch tuple: interval above 0."""
    return ci[1] > 0 and (len(ci) < 5 or ci[3] < curves.ALPHA)


def below(ci: tuple) -> bool:
    """:func:`above` for ``b − a``: the interval lies below 0 (and p < 0.05 when paired)."""
    return ci[2] < 0 and (len(ci) < 5 or ci[3] < curves.ALPHA)


def flat(ci: tuple) -> bool:
    """Rule 3 on a difference: its CI lies inside ±``curves.MARGIN``."""
    return -curves.MARGIN < ci[1] and ci[2] < curves.MARGIN


def still_rising(episodes: pd.DataFrame, algorithm: str, drivers: int | None = None) -> tuple:
    """Each seed's mean over the last 10 % of episodes minus its mean over the 10 % before, paired over seeds.

    The curve is "still rising at the end of the budget" when :func:`above` holds for it.
    """
    return paired(per_seed(episodes, algorithm, 1 - FINAL, 1, drivers),
                  per_seed(episodes, algorithm, 1 - 2 * FINAL, 1 - FINAL, drivers))


# --------------------------------------------------------------------------- the random-policy level


@functools.lru_cache(maxsize=8)
def walker_visits(side: int, horizon: int) -> np.ndarray:
    """P(one agent moving uniformly at random from the centre stands on square j after some step 1..T), shape (S,).

    Exact, by dynamic programming: column j of ``alive`` is the distribution over squares of a walker
    that has not yet stood on j; after each step the mass on j is moved into ``hit[j]``. The start
    square counts only when the walker comes back to it, as in the model.
    """
    from scipy import sparse

    squares = side * side
    step = sparse.csr_matrix((np.full(4 * squares, 0.25), (transition_table(side).ravel(), np.repeat(np.arange(squares), 4))),
                             shape=(squares, squares))  # step[t, s]: P(s -> t)
    alive = np.zeros((squares, squares))
    alive[(side // 2) * side + side // 2, :] = 1.0
    hit = np.zeros(squares)
    diagonal = np.arange(squares)
    for _ in range(horizon):
        alive = step @ alive
        hit += alive[diagonal, diagonal]
        alive[diagonal, diagonal] = 0.0
    hit.setflags(write=False)  # cached: shared by every caller
    return hit


def random_level(p: GridProblem) -> float:
    """Exact E[G] / bound when every agent moves uniformly at random (agents are then independent).

    A token pays once if any agent stands on it after some step: E[G] = sum_j V_j (1 − (1 − h_j)^n),
    with h_j from :func:`walker_visits`.
    """
    hit = walker_visits(p.side, p.horizon)
    return float(p.token_values @ (1.0 - (1.0 - hit) ** p.agents) / p.upper_bound())


def simulated_random_level(p: GridProblem, episodes: int, rng: np.random.Generator) -> float:
    """Mean G / bound of ``episodes`` episodes of uniformly random agents (a check on :func:`random_level`)."""
    from quicr_traffic.gridworld import episode_value

    total = sum(episode_value(p, rng.integers(0, 4, size=(p.agents, p.horizon))) for _ in range(episodes))
    return total / episodes / p.upper_bound()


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


#: The reference lines of the grid figures: (label, colour, line style).
START_LINE = ("start level (first 1 % of episodes, all learners)", "0.45", ":")
RANDOM_LINE = ("uniformly random agents (exact)", "0.2", "--")


def with_levels(fig, start: float | dict, random: float | dict, budget: int | None = None):
    """``fig`` (from :func:`quicr_traffic.plots.learning_curves` or :func:`~quicr_traffic.plots.scaling`) with the
    start and random-policy levels drawn: horizontal lines on a learning curve, a line over agents on a scaling
    plot (``dict`` levels by agent count); ``budget`` draws a vertical line at that episode. Its legend is redrawn."""
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.get_label() != "<colorbar>"]
    for ax in axes:
        for (label, color, style), level in ((START_LINE, start), (RANDOM_LINE, random)):
            if isinstance(level, dict):
                x = sorted(level)
                ax.plot(x, [level[n] for n in x], color=color, ls=style, lw=1.2, label=label)
            else:
                ax.axhline(level, color=color, ls=style, lw=1.2, label=label)
        if budget is not None:
            ax.axvline(budget, color="0.5", lw=0.8, ls="-.", label=f"the figures' budget ({budget} episodes)")
    entries: dict[str, object] = {}
    own = [ax for ax in axes if ax.get_legend() is not None]  # a one-panel scaling plot keeps its legend on the axes
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, handle)
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    for legend in list(fig.legends):
        legend.remove()
    where = dict(loc="center left", fontsize=8, frameon=False)
    if own:
        own[0].legend(list(entries.values()), list(entries), bbox_to_anchor=(1.01, 0.5), **where)
    else:
        fig.legend(list(entries.values()), list(entries), bbox_to_anchor=(1.0, 0.5), **where)
    return fig


# --------------------------------------------------------------------------- the section


def value_underfoot(p: GridProblem, visits: np.ndarray) -> float | np.ndarray:
    """Mean token value of the squares the agents stand on (visit-weighted, observed or not).

    ``visits`` of shape ``(S,)`` gives one number; ``(seeds, S)`` gives one per seed. High when the
    agents crowd onto the valuable squares, as the seed says local Q does; a learner that spreads out
    to observe more tokens stands on cheaper ones.
    """
    visits = np.asarray(visits, dtype=float)
    value = visits @ p.token_values / visits.sum(axis=-1)
    return float(value) if visits.ndim == 1 else value


def study_cost(s: Scenario) -> float:
    """Agent-steps of one study: episodes × agents × T, summed over sizes, times learners and seeds."""
    per_episode = sum(n * s.problem(n).horizon for n in s.drivers.count)
    return float(per_episode * s.learning.episodes * s.learning.seeds * len(s.learning.algorithms))


def start_level(episodes: pd.DataFrame, drivers: int | None = None) -> float:
    """The learners' shared starting level: the mean over learners of each one's first 1 % of episodes."""
    return float(np.mean([per_seed(episodes, a, 0, 0.01, drivers).mean()
                          for a in sorted(set(episodes["algorithm"]))]))


def section(report, data: dict, specs: dict[str, Scenario], quick: bool) -> None:
    """Append section 8 to ``report`` (an ``analysis.text.Report``)."""
    edge, rand = specs["grid_edge_40"], specs["grid_random_40"]
    problems = {"Edge": edge.problem(40), "Random": rand.problem(40)}
    scaling = specs["grid_edge_scaling"]
    long = specs[LONG["grid_edge_scaling"]]
    ablation_seeds, ablation_episodes = (2, 500) if quick else (10, 2000)
    visit_seeds = 2 if quick else 10
    studies_cost = sum(study_cost(specs[k]) for k in specs)
    extra_cost = (2 * ablation_seeds * ablation_episodes * len(ALGORITHMS) + 2 * visit_seeds * edge.learning.episodes * 2) \
        * 40 * edge.problem(40).horizon
    report.add(HEADING, "", GRID_NOTE, "")
    report.add(
        f"**Budget.** Figs. 3 and 6: {edge.learning.seeds} seeds × {edge.learning.episodes} episodes per learner "
        f"(40 agents, 20×20, T = 20; ε = {edge.learning.epsilon}, α = {edge.learning.alpha}). Figs. 4 and 7: "
        f"{scaling.learning.seeds} seeds × {scaling.learning.episodes} episodes "
        f"at {', '.join(str(n) for n in scaling.drivers.count)} agents. Their budget test: local Q and QUICR "
        f"at {long.drivers.count[0]} agents, {long.learning.seeds} seeds × {long.learning.episodes} "
        f"episodes ({LONG_FACTOR:g}× the figures' budget). Rule 1's budgets are fixed per figure ("
        + ", ".join(f"{k}: {v}" for k, v in FIGURE_BUDGET.items()) + " episodes, at least "
        f"{curves.MIN_SEEDS} seeds). Cost: {studies_cost / 1e9:.2f} × 10⁹ agent-steps in the studies, and "
        f"{extra_cost / 1e9:.2f} × 10⁹ in the ablation and visit runs computed with the section (wall times in 8.7). "
        f"\"early\" is each seed's mean over the first {EARLY:.0%} of episodes, \"final\" over the last {FINAL:.0%}; "
        "brackets are 95 % intervals: paired over seeds (bootstrap, with the sign-flip p and n; rule 2 asks for both) "
        "between learners of one study, Welch between sizes. The smallest sign-flip p over 10 seeds is "
        f"2/2¹⁰ = {2 / 2**10:.3g} (all sign patterns); over 30 seeds p = 1e-05 is the floor of its resampling.", "",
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
    sizes = [(key, n) for key in ("grid_edge_40", "grid_random_40", "grid_edge_scaling", "grid_random_scaling")
             for n in specs[key].drivers.count]
    equal = [abs(specs[k].problem(n).upper_bound() - specs[k].problem(n).token_values.sum()) < 1e-9 for k, n in sizes]
    report.add(f"The bound equals the total token value in {sum(equal)} of the {len(equal)} study sizes run here"
               + ("." if all(equal) else ": " + ", ".join(f"{k} at {n}" for (k, n), e in zip(sizes, equal) if not e)
                  + " are below it."), "")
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

    check_episodes = 200 if quick else 2000
    rng = np.random.default_rng(2024)
    levels = {name: random_level(p) for name, p in problems.items()}
    report.add("**The random-policy level** drawn in every grid figure is computed exactly: agents that move "
               "uniformly at random are independent, so E[G] = Σ_j V_j (1 − (1 − h_j)^n), with h_j the probability "
               "that one walker from the centre stands on square j after some step (a dynamic programme over the "
               f"walk). Against {check_episodes} simulated episodes of uniformly random agents, 40 agents:", "")
    report.table(pd.DataFrame([{"tokens": name, "exact": levels[name],
                                "simulated": simulated_random_level(p, check_episodes, rng)}
                               for name, p in problems.items()]), ".4f")

    report.add(f"**The state.** The learners here see (step, square); the seed's see the square alone (\"its grid "
               f"coordinate\"). An ablation, Edge tokens, 40 agents, {ablation_seeds} seeds × {ablation_episodes} "
               "episodes per learner and state, `train_grid(..., observe_time=...)`; \"with − without\" pairs the "
               "final of seed i with the step and without it:", "")
    ablation = state_ablation(problems["Edge"], edge, seeds=ablation_seeds, episodes=ablation_episodes)
    report.table(ablation_table(ablation, levels["Edge"]))
    state_line = ablation_reading(ablation, levels["Edge"], ablation_seeds, ablation_episodes,
                                  ablation_seeds >= curves.MIN_SEEDS)
    report.add(state_line, "")

    visits = {}
    for name, s in (("Edge", edge), ("Random", rand)):
        for algorithm in ("local", "quicr"):
            result = train_grid(problems[name], algorithm, s.learning.episodes, seed=s.learning.seed,
                                trials=visit_seeds, config=s.learning_config(),
                                visit_episodes=max(1, s.learning.episodes // 10))
            visits[(name, algorithm)] = result.visits  # (seeds, squares)

    for number, (key, name, fig) in enumerate((("grid_edge_40", "Edge", 3), ("grid_random_40", "Random", 6)), start=2):
        episodes, summary = data[key]
        s = specs[key]
        report.add(f"### 8.{number} Seed Fig. {fig}: 40 agents, {name} tokens", "")
        start = start_level(episodes)
        report.figure(with_levels(plots.learning_curves(episodes, title=f"Grid world, {name} tokens, 40 agents"),
                                  start, levels[name]),
                      f"{key}_curves.png",
                      f"{name} tokens, 40 agents: performance G / bound vs episode, mean ± σ over {s.learning.seeds} "
                      f"seeds; dotted: the start level ({start:.3f}); dashed: uniformly random agents, computed "
                      f"exactly ({levels[name]:.3f})")
        early = {a: per_seed(episodes, a, 0, EARLY) for a in ALGORITHMS}
        final = {a: per_seed(episodes, a, 1 - FINAL, 1) for a in ALGORITHMS}
        first = {a: per_seed(episodes, a, 0, 0.01) for a in ALGORITHMS}
        underfoot = {a: value_underfoot(problems[name], visits[(name, a)]) for a in ("local", "quicr")}
        report.table(pd.DataFrame([{
            "algorithm": a, "early": f"{early[a].mean():.3f} ± {early[a].std(ddof=1):.3f}",
            "final": f"{final[a].mean():.3f} ± {final[a].std(ddof=1):.3f}",
            "token value underfoot": (f"{underfoot[a].mean():.3f} ± {underfoot[a].std(ddof=1):.3f}"
                                      if a in underfoot else "—"),
        } for a in ALGORITHMS]))
        report.add(f"(Token value underfoot: the mean value of the squares the agents stand on, whether observed or "
                   f"not; {visit_seeds} further seeds of local Q and QUICR, last 10 % of episodes.)", "")
        claims = fig_claims(name, early, final, first, underfoot, still_rising(episodes, "dl"))
        claims_table(report, claims, s, key, state_line)

    report.add("### 8.4 Congregation: where the agents spend their steps", "")
    crowd = {name: paired(value_underfoot(problems[name], visits[(name, "local")]),
                          value_underfoot(problems[name], visits[(name, "quicr")])) for name in problems}
    report.figure(visit_maps(problems, {k: v.sum(axis=0) for k, v in visits.items()}, ("local", "quicr")),
                  "grid_visits.png",
                  f"Share of agent-steps on each square, last 10 % of {edge.learning.episodes} episodes, "
                  f"{visit_seeds} seeds; token value underfoot, "
                  + "; ".join(f"{name}: {ci_text('local', 'QUICR', c)}" for name, c in crowd.items()))

    for number, (key, name, fig) in enumerate((("grid_edge_scaling", "Edge", 4), ("grid_random_scaling", "Random", 7)),
                                              start=5):
        episodes, summary = data[key]
        s = specs[key]
        counts = sorted(s.drivers.count)
        scale_levels = {n: random_level(s.problem(n)) for n in counts}
        starts = {n: start_level(episodes, n) for n in counts}
        report.add(f"### 8.{number} Seed Fig. {fig}: scaling, {name} tokens", "")
        report.figure(with_levels(plots.scaling(summary, title=f"Grid world scaling, {name} tokens"), starts,
                                  scale_levels),
                      f"{key}_scaling.png",
                      f"{name} tokens: final performance G / bound vs agents (grid and T scaled), mean ± σ over "
                      f"{s.learning.seeds} seeds × {s.learning.episodes} episodes; dotted: the start level at each "
                      "size; dashed: uniformly random agents at each size, computed exactly")
        table = []
        for n in counts:
            p = s.problem(n)
            row = {"agents": n, "grid": f"{p.side}×{p.side}", "T": p.horizon}
            for a in ALGORITHMS:
                row[a] = float(per_seed(episodes, a, 1 - FINAL, 1, n).mean())
            row["start (first 1 %, all)"] = starts[n]
            row["uniformly random agents"] = scale_levels[n]
            table.append(row)
        table = pd.DataFrame(table)
        report.table(table)
        long_key = LONG.get(key)
        long_episodes = data[long_key][0] if long_key else None
        long_spec = specs[long_key] if long_key else long_study(s, int(LONG_FACTOR * s.learning.episodes))
        claims = scaling_claims(episodes, table, counts, name)
        if long_key:
            claims.append(long_claim(long_episodes, episodes, counts, long_spec, key, data[SMALL[key]][0]))
        claims_table(report, claims, s, key, state_line)
        budget_test(report, episodes, long_episodes, counts, long_spec, scale_levels, name, key, data[SMALL[key]][0])
    report.add("<details><summary>grid-world studies</summary>", "")
    for key, s in specs.items():
        report.add(f"{key}:", "", "```toml", to_toml(s).strip(), "```", "")
    report.add("</details>", "")


def state_ablation(p: GridProblem, s: Scenario, *, seeds: int, episodes: int) -> dict[tuple[str, bool], np.ndarray]:
    """Performance per (seed, episode) of every learner with the state (step, square) (``True``) and the square alone."""
    return {(a, timed): train_grid(p, a, episodes, seed=s.learning.seed, trials=seeds, config=s.learning_config(),
                                   observe_time=timed).performance
            for a in ALGORITHMS for timed in (True, False)}


def _first(perf: np.ndarray) -> np.ndarray:
    return perf[:, : max(1, perf.shape[1] // 100)].mean(axis=1)


def _final(perf: np.ndarray) -> np.ndarray:
    return perf[:, -max(1, perf.shape[1] // 10):].mean(axis=1)


def ablation_table(runs: dict[tuple[str, bool], np.ndarray], level: float) -> pd.DataFrame:
    """First 1 % and last 10 % with and without the step, and the two tests of :func:`ablation_fails`."""
    fails = ablation_fails(runs, level)
    rows = []
    for a in ALGORITHMS:
        timed, alone = runs[(a, True)], runs[(a, False)]
        rows.append({
            "algorithm": a,
            "(step, square): first 1 %": float(_first(timed).mean()),
            "(step, square): last 10 %": float(_final(timed).mean()),
            "square alone: first 1 %": float(_first(alone).mean()),
            "square alone: last 10 %": float(_final(alone).mean()),
            "with − without, last 10 %": diff_text(paired(_final(timed), _final(alone))),
            "square alone − random agents, last 10 %": diff_text(_above_level(_final(alone), level)),
            "fails without the step": "yes" if fails[a] else "no",
        })
    return pd.DataFrame(rows)


def _above_level(values: np.ndarray, level: float) -> tuple:
    return paired(values, np.full(values.shape, level))


def ablation_fails(runs: dict[tuple[str, bool], np.ndarray], level: float) -> dict[str, bool]:
    """A learner *fails without the step* when its final with the square alone is not above the random-policy level
    (:func:`above` on the per-seed difference) and is below its final with the step (:func:`above` on the pair)."""
    return {a: not above(_above_level(_final(runs[(a, False)]), level))
            and above(paired(_final(runs[(a, True)]), _final(runs[(a, False)]))) for a in ALGORITHMS}


def ablation_reading(runs: dict[tuple[str, bool], np.ndarray], level: float, seeds: int, episodes: int,
                     enough: bool) -> str:
    """The sentence on the state printed above every claim table, read from the ablation.

    ``enough``: the ablation meets rule 1's seed count; below it the sentence says that it is descriptive.
    """
    fails = ablation_fails(runs, level)
    failing = [a for a in ALGORITHMS if fails[a]]
    rest = [a for a in ALGORITHMS if not fails[a]]
    head = ("**State:** these learners see (step, square), not the seed's state (the square alone). The ablation in "
            f"8.1 ({seeds} seeds × {episodes} episodes, Edge, 40 agents"
            + ("" if enough else f"; below rule 1's {curves.MIN_SEEDS} seeds, so descriptive") + ") ")
    rule = f"(fails: no higher than uniformly random agents, {level:.3f}, and below its final with the step)"
    if not rest:
        return head + f"shows every learner failing without the step {rule}."
    text = head + (f"shows {len(failing)} of {len(ALGORITHMS)} learners failing without the step {rule}"
                   + (f": {', '.join(failing)}" if failing else "") + "; ")
    return text + "; ".join(
        f"{a} ends at {_final(runs[(a, False)]).mean():.3f} with the square alone against "
        f"{_final(runs[(a, True)]).mean():.3f} with the step" for a in rest) + "."


def claims_table(report, claims: list[tuple[str, str, str]], s: Scenario, key: str, state_line: str) -> None:
    """The claims under the state sentence, each verdict withdrawn where the study is below rule 1 (``curves.enough``)."""
    full = FIGURE_BUDGET[key]
    report.add(state_line, "")
    if not curves.enough(s.learning.seeds, s.learning.episodes, full):
        report.add(f"Rule 1: {s.learning.seeds} seeds × {s.learning.episodes} episodes is below {curves.MIN_SEEDS} seeds "
                   f"× {full} episodes, so these claims get **no verdict**; the numbers are descriptive.", "")
        claims = [(claim, measured, curves.NO_VERDICT) for claim, measured, _ in claims]
    report.table(pd.DataFrame(claims, columns=["seed's claim", "measured here", "verdict"]))


def poor(final: dict, learner: str, other_baseline: str) -> tuple[str, str]:
    """"``learner`` performs poorly": it ends below every learner but the other baseline (rule 2 against each);
    **partly** when it ends below the best of them only. Returns (measured text, verdict)."""
    rivals = [a for a in ALGORITHMS if a not in (learner, other_baseline)]
    tests = {a: paired(final[a], final[learner]) for a in rivals}
    best = max(rivals, key=lambda a: final[a].mean())
    text = "; ".join(ci_text(a, learner, tests[a]) for a in rivals)
    return text, verdict(all(above(c) for c in tests.values()), partly=above(tests[best]))


def fig_claims(name: str, early: dict, final: dict, first: dict, underfoot: dict,
               dl_rising: tuple) -> list[tuple[str, str, str]]:
    """The seed's claims on Figs. 3 and 6, each with its rule.

    Args:
        early, final, first: per-seed means over the first 5 %, the last 10 % and the first 1 % of episodes.
        underfoot: per-seed token value underfoot of local Q and QUICR (:func:`value_underfoot`).
        dl_rising: :func:`still_rising` of DL.
    """
    q_local = paired(final["q"], final["local"])
    crowd = paired(underfoot["local"], underfoot["quicr"])
    others = [a for a in ALGORITHMS if a != "quicr"]
    runner_up = max(others, key=lambda a: final[a].mean())
    best = paired(final["quicr"], final[runner_up])
    dl_early, dl_final = paired(early["dl"], early["quicr"]), paired(final["quicr"], final["dl"])
    dl_first = paired(first["dl"], first["quicr"])
    fastest = max(ALGORITHMS, key=lambda a: first[a].mean())
    local_text, local_verdict = poor(final, "local", "q")
    q_text, q_verdict = poor(final, "q", "local")
    claims = [
        # Rule (poor): below QUICR and DL, rule 2 against each; partly: below the better of them only.
        ("Local Q performs poorly (rule: ends below every learner but Q)", local_text, local_verdict),
        # Rule: local's agents stand on more valuable squares than QUICR's (rule 2, paired over the visit seeds).
        ("… because all its agents go for the valuable tokens (token value underfoot, local above QUICR)",
         ci_text("local", "QUICR", crowd), verdict(above(crowd))),
        # Rule (poor): below QUICR and DL, rule 2 against each; partly: below the better of them only.
        ("Q performs poorly, little influence on its reward (rule: ends below every learner but local Q)",
         q_text, q_verdict),
    ]
    if name == "Edge":
        # Rule: Q's final above local's final (rule 2).
        claims.append(("Q eventually outperforms local Q", ci_text("Q", "local", q_local), verdict(above(q_local))))
    else:
        # Rule: Q's final below local's (rule 2 on local − Q).
        claims.append(("Q does even worse than local Q", ci_text("Q", "local", q_local), verdict(below(q_local))))
    claims += [
        # Rule: QUICR's final is the highest, rule 2 over the runner-up (partly: highest mean only).
        ("QUICR learns quickly and ends highest",
         f"{ci_text('QUICR', runner_up, best)} (runner-up {runner_up}); QUICR early {early['quicr'].mean():.3f}",
         verdict(above(best), partly=best[0] > 0)),
        # Rule: DL's early window (first 5 %) above QUICR's (rule 2).
        ("DL learns faster than QUICR at first",
         f"early {ci_text('DL', 'QUICR', dl_early)}"
         + ("; QUICR is ahead early (rule 2)" if below(dl_early) else "")
         + f"; first 1 %: {ci_text('DL', 'QUICR', dl_first)} (highest there: {fastest})", verdict(above(dl_early))),
        # Rule: QUICR − DL final above 0 (rule 2), and DL's last 10 % − the 10 % before (still_rising) has its CI
        # inside ±MARGIN (rule 3's equivalence margin: flat); partly: below QUICR but not flat.
        ("DL stagnates below QUICR (rule: ends below QUICR, and its last 10 % − the 10 % before lies inside "
         f"±{curves.MARGIN:g})",
         f"final {ci_text('QUICR', 'DL', dl_final)}; DL's last 10 % − the 10 % before: {ci_text('last', 'before', dl_rising)}",
         verdict(above(dl_final) and flat(dl_rising), partly=above(dl_final))),
    ]
    return claims


def scaling_claims(episodes: pd.DataFrame, table: pd.DataFrame, counts: list[int], name: str) -> list[tuple[str, str, str]]:
    """The seed's claims on Figs. 4 and 7, each with its rule (``table``: the finals and levels by size)."""
    small, large = counts[0], counts[-1]
    final = {(a, n): per_seed(episodes, a, 1 - FINAL, 1, n) for a in ALGORITHMS for n in counts}
    q_drop = welch_ci(final[("q", small)], final[("q", large)])
    local_drop = welch_ci(final[("local", small)], final[("local", large)])
    quicr_drop = welch_ci(final[("quicr", small)], final[("quicr", large)])
    quicr_ratio = final[("quicr", large)].mean() / final[("quicr", small)].mean()
    wins = {(a, n): paired(final[("quicr", n)], final[(a, n)]) for a in ("q", "local") for n in counts}
    won = [n for n in counts if above(wins[("q", n)]) and above(wins[("local", n)])]
    claims = [
        # Rule: Q's final at the largest size below its final at 40 agents (Welch interval of the drop above 0).
        ("Q deteriorates as agents are added", f"Q at {small}: {final[('q', small)].mean():.3f}, at {large}: "
         f"{final[('q', large)].mean():.3f}; {ci_text(f'Q@{small}', f'Q@{large}', q_drop)}", verdict(above(q_drop))),
    ]
    if name == "Edge":
        # Rule: local's final at the largest size below its final at 40 agents (Welch interval of the drop above 0).
        claims.append(("Local Q also scales poorly", f"local at {small}: {final[('local', small)].mean():.3f}, at "
                       f"{large}: {final[('local', large)].mean():.3f}; "
                       f"{ci_text(f'local@{small}', f'local@{large}', local_drop)}", verdict(above(local_drop))))
        # Rule: at every size, Q's and local's finals lie within BARELY of the uniformly random agents' level;
        # partly: Q's only.
        gains = {a: (table[a] - table["uniformly random agents"]).to_numpy() for a in ("q", "local")}
        claims.append((f"Q and local Q perform barely above random at every size (rule: within {BARELY:g} of "
                       "uniformly random agents)",
                       "final − random agents: " + "; ".join(f"{a} " + ", ".join(f"{g:+.3f}" for g in gains[a])
                                                             for a in gains),
                       verdict(all(abs(g) < BARELY for a in gains for g in gains[a]),
                               partly=all(abs(g) < BARELY for g in gains["q"]))))
    claims += [
        # Rule: QUICR's final at the largest size is at least KEEPS of its final at 40 agents.
        ("QUICR " + ("achieves high performance even with many agents" if name == "Edge"
                     else "is not strongly affected by the size of the problem")
         + f" (rule: at {large} agents at least {KEEPS:.0%} of its {small}-agent final)",
         f"QUICR at {large} / at {small} = {quicr_ratio:.2f}; {ci_text(f'QUICR@{small}', f'QUICR@{large}', quicr_drop)}",
         verdict(quicr_ratio >= KEEPS)),
        # Rule: at every size QUICR ends above Q and above local (rule 2 on each); partly: at some sizes.
        ("QUICR outperforms local and Q" + (" (Fig. 4: \"in contrast\")" if name == "Edge" else "")
         + " at every size",
         "QUICR − local: " + ", ".join(f"{n}: {wins[('local', n)][0]:+.3f} [{wins[('local', n)][1]:+.3f}, "
                                       f"{wins[('local', n)][2]:+.3f}]" for n in counts)
         + f"; above both (rule 2) at: {', '.join(map(str, won)) or 'no size'}",
         verdict(len(won) == len(counts), partly=bool(won))),
    ]
    return claims


def long_finals(long: pd.DataFrame, budget: int, algorithm: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-seed finals of a long run at the figures' budget (its episodes ``0.9 budget .. budget − 1``) and at its end."""
    n = int(long["episode"].max()) + 1
    return (per_seed(long, algorithm, (1 - FINAL) * budget / n, budget / n),
            per_seed(long, algorithm, 1 - FINAL, 1))


def small_at(small_study: pd.DataFrame | None, episodes: pd.DataFrame, small: int, budget: int) -> np.ndarray | None:
    """QUICR's per-seed mean over episodes ``0.9 budget .. budget − 1`` at the smallest size, read from the
    40-agent study (:data:`SMALL`, the same problem run longer): its first seeds, when they begin as the scaling
    study's runs bit for bit and run at least ``budget`` episodes; ``None`` otherwise."""
    if small_study is None:
        return None
    longer, _ = curves.seed_matrix(small_study, "quicr")
    short, _ = curves.seed_matrix(episodes, "quicr", small)
    seeds, length = short.shape
    if longer.shape[0] < seeds or longer.shape[1] < budget or not np.array_equal(longer[:seeds, :length], short):
        return None
    return longer[:seeds, int((1 - FINAL) * budget):budget].mean(axis=1)


def long_claim(long: pd.DataFrame, episodes: pd.DataFrame, counts: list[int], s: Scenario,
               key: str, small_study: pd.DataFrame | None) -> tuple[str, str, str]:
    """The "not strongly affected by scale" rule again, QUICR at both sizes given the long budget.

    ``s`` is the long study, ``key`` its figure's scaling study; rule 1 asks for ``LONG_FACTOR`` × that figure's
    budget. The smallest size at the long budget comes from :func:`small_at`; without it, from the scaling study.
    """
    small, large = counts[0], s.drivers.count[0]
    budget = int(episodes["episode"].max()) + 1
    _, end = long_finals(long, budget, "quicr")
    base = small_at(small_study, episodes, small, s.learning.episodes)
    ok = curves.enough(s.learning.seeds, s.learning.episodes, int(LONG_FACTOR * FIGURE_BUDGET[key]))
    if base is None:
        base, seen = per_seed(episodes, "quicr", 1 - FINAL, 1, small), f"at {small} after {budget}"
    else:
        seen = (f"at {small} after the same {s.learning.episodes} (the {SMALL[key]} study's first {base.size} seeds, "
                "the scaling study's runs continued)")
    ratio = end.mean() / base.mean()
    return (f"… the same, QUICR at {large} agents given {s.learning.episodes} episodes (the budget test; rule 1: "
            f"{curves.MIN_SEEDS} seeds × {LONG_FACTOR:g}× the figure's budget)",
            f"QUICR at {large} after {s.learning.episodes} episodes / {seen} = {ratio:.2f}; "
            f"{ci_text(f'QUICR@{small}', f'QUICR@{large}', welch_ci(base, end))}",
            verdict(ratio >= KEEPS) if ok else curves.NO_VERDICT)


def budget_test(report, episodes: pd.DataFrame, long: pd.DataFrame | None, counts: list[int], s: Scenario,
                levels: dict[int, float], name: str, key: str, small_study: pd.DataFrame | None = None) -> None:
    """Is QUICR's fall with scale under-training? Curves still rising at the figure's budget, and the long runs
    ``long`` of the study ``s`` (``None``: not run, and ``s`` is what they would have been); ``small_study``
    gives the smallest size at the long budget (:func:`small_at`)."""
    budget = int(episodes["episode"].max()) + 1
    large, small = s.drivers.count[0], counts[0]
    report.add(f"**Is the fall with scale under-training?** First, whether each curve is still rising at the end of "
               f"the figure's {budget} episodes: each seed's mean over the last 10 % minus its mean over the 10 % "
               "before, paired over seeds (\"rising\" by rule 2):", "")
    rows = []
    for n in counts:
        row = {"agents": n}
        for a in ALGORITHMS:
            c = still_rising(episodes, a, n)
            row[a] = f"{c[0]:+.4f} [{c[1]:+.4f}, {c[2]:+.4f}]" + (" rising" if above(c) else "")
        rows.append(row)
    report.table(pd.DataFrame(rows))
    rising = {a: [n for n in counts if above(still_rising(episodes, a, n))] for a in ("local", "quicr")}
    rising_text = (f"At the figure's budget QUICR is still rising (rule 2) at "
                   f"{', '.join(map(str, rising['quicr'])) or 'no size'} and local Q at "
                   f"{', '.join(map(str, rising['local'])) or 'no size'} (agents).")
    if long is None:
        report.add(f"{rising_text} No long runs for {name} tokens: local Q and QUICR at {large} agents for "
                   f"{s.learning.episodes} episodes would add {study_cost(s) / 1e9:.2f} × 10⁹ agent-steps, more than "
                   "this machine's share allowed; whether the fall closes with training is open here.", "")
        return
    start = start_level(long)
    report.figure(with_levels(plots.learning_curves(long, title=f"Grid world, {name} tokens, {large} agents, "
                                                                 f"{s.learning.episodes} episodes"),
                              start, levels.get(large, random_level(s.problem(large))), budget=budget),
                  f"{LONG[key]}_curves.png",
                  f"{name} tokens, {large} agents: local Q and QUICR for {s.learning.episodes} episodes, mean ± σ "
                  f"over {s.learning.seeds} seeds; dotted: the start level ({start:.3f}); dashed: uniformly random "
                  "agents, computed exactly; dash-dot: the figures' budget")
    scaling_runs = {a: curves.seed_matrix(episodes, a, large)[0] for a in LONG_ALGORITHMS}
    long_runs = {a: curves.seed_matrix(long, a)[0] for a in LONG_ALGORITHMS}
    prefix = all(long_runs[a].shape[0] == scaling_runs[a].shape[0]
                 and np.array_equal(long_runs[a][:, :budget], scaling_runs[a]) for a in LONG_ALGORITHMS)
    rows, gains, ends = [], {}, {}
    for a in LONG_ALGORITHMS:
        at_budget, end = long_finals(long, budget, a)
        gains[a], ends[a] = paired(end, at_budget), end
        rows.append({"algorithm": a, f"final at {budget}": float(at_budget.mean()),
                     f"final at {s.learning.episodes}": float(end.mean()),
                     "gain": ci_text(str(s.learning.episodes), str(budget), gains[a]),
                     "still rising at the end": ci_text("last", "before", still_rising(long, a))})
    report.add(f"Then the long runs: local Q and QUICR at {large} agents for {s.learning.episodes} episodes, "
               f"{s.learning.seeds} seeds; \"final at {budget}\" is each seed's mean over episodes "
               f"{int((1 - FINAL) * budget)}–{budget - 1} of the same runs. "
               + (f"Their first {budget} episodes are the scaling study's {large}-agent runs bit for bit (a run is a "
                  "prefix of a longer one)." if prefix else
                  f"(Their first {budget} episodes differ from the scaling study's {large}-agent runs.)"), "")
    report.table(pd.DataFrame(rows))
    vs_local = paired(ends["quicr"], ends["local"])
    at_small = per_seed(episodes, "quicr", 1 - FINAL, 1, small).mean()
    small_long = small_at(small_study, episodes, small, s.learning.episodes)
    # Equal budgets where the smallest size was run as long; else the smallest size at the figure's budget.
    at_small_long = at_small if small_long is None else small_long.mean()
    reading = under_training(per_seed(episodes, "quicr", 1 - FINAL, 1, large).mean() / at_small,
                             ends["quicr"].mean() / at_small_long, gains["quicr"], still_rising(long, "quicr"))
    reading += ("" if small_long is None else
                f" (both sizes at {s.learning.episodes} episodes: QUICR at {small} reaches {at_small_long:.3f} there, "
                f"against {at_small:.3f} at {budget}, in the {SMALL[key]} study's first {small_long.size} seeds, the "
                "scaling study's runs continued bit for bit)")
    enough = curves.enough(s.learning.seeds, s.learning.episodes, int(LONG_FACTOR * FIGURE_BUDGET[key]))
    report.add(("Reading (computed from the rows above): " if enough else
                "Reading (descriptive: the long runs are below rule 1): ")
               + f"at {large} agents, {reading}. At the end of the long runs {ci_text('QUICR', 'local', vs_local)}, "
               "so QUICR " + ("ends above local Q" if above(vs_local) else "ends below local Q" if below(vs_local)
                             else "and local Q are not told apart (rule 2)") + f" at {large} agents. {rising_text}", "")


def under_training(ratio_budget: float, ratio_long: float, gain: tuple, rising: tuple) -> str:
    """Whether QUICR's fall with scale is under-training, from the long runs at the largest size.

    Args:
        ratio_budget, ratio_long: QUICR's final at the largest size over its final at the smallest, at the
            figure's budget and at the end of the long runs.
        gain: :func:`paired` gain of the long runs' end over the same runs at the figure's budget.
        rising: :func:`still_rising` of QUICR at the end of the long runs.
    """
    keeps = f"QUICR keeps {ratio_long:.2f} of its smallest-size final at the end of the long runs"
    if ratio_budget >= KEEPS:
        return (f"QUICR keeps {ratio_budget:.2f} of its smallest-size final already at the figure's budget, so there "
                f"is no fall by the rule ({KEEPS:.0%}) to explain")
    if above(gain) and ratio_long >= KEEPS:
        return (f"the fall at the figure's budget is under-training: {keeps} ({ratio_budget:.2f} at the budget; the "
                f"rule asks {KEEPS:.0%})")
    if above(gain) and above(rising):
        return (f"part of the fall is under-training (QUICR gains {gain[0]:+.3f}), and how much is open: {keeps} "
                f"({ratio_budget:.2f} at the budget) and is still rising at the end")
    if above(gain):
        return (f"part of the fall is under-training (QUICR gains {gain[0]:+.3f}) and the rest is not: {keeps} "
                f"({ratio_budget:.2f} at the budget) and has stopped rising")
    if ratio_long >= KEEPS:
        return (f"open: {keeps} ({ratio_budget:.2f} at the budget), but its gain over the longer budget is not "
                "significant")
    return (f"the fall is not under-training: QUICR gains nothing significant over the longer budget; {keeps} "
            f"({ratio_budget:.2f} at the budget)")


GRID_NOTE = (
    "The domain as built in `quicr_traffic/gridworld.py` (its docstring is the full definition): all agents start on "
    "the centre square; four moves, action 0 = right; a move off the grid stays put; after each step an agent observes "
    "its square's token, which pays its value only the first time anyone observes it in the episode, once however "
    "many observe it at that step. The learners' state is (step, square), not the seed's (the square alone); the "
    "ablation in 8.1 measures the difference (`observe_time = false` in a scenario's [grid] runs the seed's state). "
    "Conjecture (the authors'): with undiscounted returns to a fixed final step the value of a square depends on the "
    "time left, and with the square alone the bootstrapped values of neighbouring squares feed each other (nothing "
    "pays on a revisit), so agents learn to shuttle. QUICR's counterfactual removes the agent at the current step only "
    "(the absorbing state observes nothing); DL's puts it on the square right of its previous one. A consequence of "
    "first-observation pay: two agents reaching a new token together get nothing under QUICR, both get it in full "
    "under local Q. Performance is G divided by an upper bound: the best assignment of distinct tokens to the n·T "
    "(agent, step) slots with a square at distance d only observable from step d on, solved exactly by the greedy "
    "rule on its transversal matroid (8.1 says where it equals the total token value)."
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
