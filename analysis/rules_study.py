"""The rules study: the four reward schemes under the five learning rules, on the abstract model.

    python -m analysis.rules_study            # the budget stated in the section; inserts it into REPORT.md
    python -m analysis.rules_study --quick    # seconds; prints the section, writes nothing into REPORT.md
    python -m analysis.rules_study --reuse    # rewrite the section from the stored per-seed values

The seed's last sentence says QUICR-learning "extends to TD(lambda), Sarsa-learning
and Monte Carlo estimation". This study trains global Q (``q``), ``local``,
``quicr`` and ``dl`` under each rule of :data:`quicr_traffic.learners.RULES` on the
traffic_50 problem (9 roads, 8 steps, capacities scaled with the drivers) at 50
and 500 drivers, with greedy (epsilon = 0) evaluations during training, then sweeps
lambda (:data:`LAMBDAS`) under Sarsa(lambda) and Watkins's Q(lambda), and
writes one section of ``analysis/REPORT.md`` between ``<!-- rules-study:start -->``
and ``<!-- rules-study:end -->`` (replaced if present, else put before appendix A),
plus ``analysis/figures/rules_study.png`` and ``analysis/figures/rules_lambda.png``.
The full budget ends with a small spot check on the SUMO ring (one non-TD(0) rule,
:data:`RING_CHECK`).

Seeds are common random numbers: trial ``i`` draws the same uniforms under every
scheme, rule and lambda (:func:`quicr_traffic.learners.trial_seeds`), so comparisons
pair seed with seed (:func:`quicr_traffic.stats.paired_comparison`).

Every interpretive sentence of the section is computed from the results and worded
by a gate (a paired CI and p, or :func:`trend`); a reading the data do not test is
printed as "Conjecture (this report's, not tested here): ..."
(this report's reading, not the seed's).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analysis.markers import insert_between
from analysis.outline import number, title

ROOT = Path(__file__).resolve().parents[1]
SCHEMES = ("q", "local", "quicr", "dl")
OTHERS = ("q", "local", "dl")
RULE_ORDER = ("q", "sarsa", "q_lambda", "td_lambda", "monte_carlo")
RULE_LABELS = {"q": "TD(0) Q", "sarsa": "Sarsa(0)", "q_lambda": "Watkins Q(λ)", "td_lambda": "Sarsa(λ)",
               "monte_carlo": "Monte Carlo"}
SCHEME_LABELS = {"q": "global Q", "local": "local", "quicr": "QUICR", "dl": "DL"}
START, END = "<!-- rules-study:start -->", "<!-- rules-study:end -->"
FIGURE = "rules_study.png"
LAMBDA_FIGURE = "rules_lambda.png"
#: The lambda sweep: these values under each trace rule. lambda = 0 is the rule's one-step
#: version (:data:`ONE_STEP`), and the main study's own lambda run is reused, not rerun.
LAMBDAS = (0.0, 0.5, 0.9, 1.0)
SWEEP_RULES = ("td_lambda", "q_lambda")
#: The one-step rule each trace rule reduces to at lambda = 0.
ONE_STEP = {"td_lambda": "sarsa", "q_lambda": "q"}
SWEEP_LABELS = {"td_lambda": "Sarsa(λ)", "q_lambda": "Watkins Q(λ)"}
#: A paired difference counts as shown when its 95 % CI excludes 0 and its sign-flip p is below this.
ALPHA = 0.05


@dataclass(frozen=True)
class Budget:
    """What the study runs."""

    runs: dict[int, tuple[int, int]]
    """drivers -> (seeds, episodes)."""
    eval_points: int = 10
    """Greedy evaluations per run (``eval_every = episodes / eval_points``), plus one before training."""
    eval_episodes: int = 10
    """Greedy episodes per evaluation point."""
    engine: str = "numba"
    """``numba`` for the study; the quick budget uses the bit-identical numpy reference so
    that it pays no kernel compilation."""
    sweep: tuple[int, ...] = ()
    """Driver counts of ``runs`` at which lambda is swept (:data:`LAMBDAS`), with ``runs``'s seeds and episodes."""


FULL = Budget(runs={50: (20, 2000), 500: (14, 2000)}, sweep=(50, 500))
#: The SUMO ring spot check: (seeds, episodes, eval_every, eval_episodes), 50 drivers, QUICR and DL
#: under TD(0) and Monte Carlo. Not part of the quick budget (SUMO costs seconds per run).
RING_CHECK = (2, 300, 100, 5)
RING_RULES = ("q", "monte_carlo")
RING_ALGORITHMS = ("quicr", "dl")
QUICK = Budget(runs={50: (2, 60), 500: (2, 10)}, eval_points=2, eval_episodes=2, engine="numpy", sweep=(50,))


def problem_for(drivers: int):
    """traffic_50's road problem (capacities scaled to ``drivers``)."""
    from quicr_traffic import scenario as scenario_io

    s = scenario_io.with_overrides(scenario_io.builtin("traffic_50"), drivers=(drivers,))
    return s.problem(drivers), s.learning_config()


#: What :func:`run` keeps of every run (and, prefixed ``sweep_``, of every sweep run): each seed's final, greedy
#: value, the seed-mean curve, the run's digest, each seed's final at half the budget (rule 1's budget test) and its
#: mean over its first W episodes (its start, for the learned test).
PER_RUN = ("final", "greedy", "curves", "digests", "half", "start")


def random_level(drivers: int) -> float:
    """The exact random level of the study's problem at ``drivers`` (:func:`analysis.seed_figures.random_level_of`)."""
    from analysis.seed_figures import random_level_of
    from quicr_traffic import scenario as scenario_io

    return random_level_of(scenario_io.with_overrides(scenario_io.builtin("traffic_50"), drivers=(drivers,)), drivers)


def _digest(result) -> str:
    """SHA-256 of a run's final Q-tables, final occupancies and greedy evaluations: equal runs, equal digests."""
    h = hashlib.sha256()
    for array in (result.q, result.occupancy, result.evaluation.performance):
        h.update(np.ascontiguousarray(array).tobytes())
    return h.hexdigest()


def run(budget: Budget, *, progress: bool = True) -> dict:
    """Train every (drivers, rule, scheme) for the budget's seeds, then the lambda sweep.

    Returns:
        ``{"final": {(n, rule, scheme): (seeds,)}, "greedy": same, "curves": {(n, rule, scheme):
        (episodes,)}, "digests": {(n, rule, scheme): str}, "seconds": {n: s}}``, and for the
        sweep ``"sweep_final"``, ``"sweep_greedy"``, ``"sweep_curves"``, ``"sweep_digests"``
        keyed ``(n, rule, lam, scheme)`` and ``"sweep_seconds"`` ``{n: s}``. ``final`` is each
        seed's mean ``G/G*`` over the last 10 % of training episodes (epsilon-greedy, as
        ``summary.csv``), ``greedy`` its mean over the last greedy evaluation point (after the
        last training episode), ``curves`` the seed-mean ``G/G*`` of every episode. The sweep's
        run at the main study's lambda is the main study's (the same configuration and draws).
    """
    from dataclasses import replace

    from analysis import curves
    from quicr_traffic.learners import train
    from quicr_traffic.progress import Progress

    out: dict = {k: {} for k in ("seconds", "sweep_seconds", *PER_RUN, *(f"sweep_{k}" for k in PER_RUN))}

    def one(problem, config, scheme, seeds, episodes, bar):
        result = train(problem, scheme, episodes, seed=0, trials=seeds, config=config, engine=budget.engine,
                       eval_every=max(1, episodes // budget.eval_points), eval_episodes=budget.eval_episodes,
                       progress=bar.advance)
        bar.runs_done(1)
        perf = result.performance
        tail = max(1, round(0.1 * episodes))
        return (perf[:, -tail:].mean(axis=1), result.evaluation.performance[:, -1].mean(axis=1), perf.mean(axis=0),
                _digest(result), curves.half_final_per_seed(perf), perf[:, : curves.window_size(episodes)].mean(axis=1))

    kinds = PER_RUN
    for n, (seeds, episodes) in budget.runs.items():
        problem, base = problem_for(n)
        started = time.perf_counter()
        total = len(RULE_ORDER) * len(SCHEMES) * seeds * episodes
        with Progress(total=total, runs=len(RULE_ORDER) * len(SCHEMES), label=f"rules study n={n}",
                      enabled=None if progress else False) as bar:
            for rule in RULE_ORDER:
                config = replace(base, rule=rule)
                for scheme in SCHEMES:
                    for kind, value in zip(kinds, one(problem, config, scheme, seeds, episodes, bar)):
                        out[kind][n, rule, scheme] = value
        out["seconds"][n] = time.perf_counter() - started
    for n in budget.sweep:
        seeds, episodes = budget.runs[n]
        problem, base = problem_for(n)
        todo = [(rule, lam) for rule in SWEEP_RULES for lam in LAMBDAS if lam != base.lam]
        started = time.perf_counter()
        with Progress(total=len(todo) * len(SCHEMES) * seeds * episodes, runs=len(todo) * len(SCHEMES),
                      label=f"lambda sweep n={n}", enabled=None if progress else False) as bar:
            for rule in SWEEP_RULES:
                for lam in LAMBDAS:
                    for scheme in SCHEMES:
                        if lam == base.lam:
                            values = tuple(out[kind][n, rule, scheme] for kind in kinds)
                        else:
                            values = one(problem, replace(base, rule=rule, lam=lam), scheme, seeds, episodes, bar)
                        for kind, value in zip(kinds, values):
                            out["sweep_" + kind][n, rule, lam, scheme] = value
        out["sweep_seconds"][n] = time.perf_counter() - started
    return out


def ring_check(data: Path, *, progress: bool = True) -> dict:
    """The SUMO ring spot check through :func:`quicr_traffic.study.run_study` (one worker, resumable).

    Returns:
        ``{rule: summary rows}`` (``quicr_traffic.tables.summarize`` of each rule's runs, plus
        ``greedy_untrained``: the greedy episodes before training), ``"seconds"``: the wall time,
        and ``"load"``: the 1-minute load average when it finished (None where the OS has none).
    """
    from dataclasses import replace

    import pandas as pd

    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.study import run_study
    from quicr_traffic.tables import evaluation_rows, summarize

    seeds, episodes, every, per_point = RING_CHECK
    started = time.perf_counter()
    out: dict = {}
    for rule in RING_RULES:
        s = scenario_io.with_overrides(scenario_io.builtin("sumo_ring"), seeds=seeds, episodes=episodes,
                                       algorithms=RING_ALGORITHMS)
        s = replace(s, name=f"rules-ring-{rule}",
                    learning=replace(s.learning, rule=rule, eval_every=every, eval_episodes=per_point))
        run_study(s, data / f"ring-{rule}", workers=1, progress=progress, plots=False)
        episodes_table = pd.read_parquet(data / f"ring-{rule}" / "episodes.parquet")
        summary = summarize(episodes_table)
        evals = evaluation_rows(episodes_table)
        untrained = evals[evals["episode"] == 0].groupby("algorithm")["performance"].mean()
        out[rule] = summary.assign(greedy_untrained=summary["algorithm"].map(untrained))
    out["seconds"] = time.perf_counter() - started
    out["load"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return out


# --------------------------------------------------------------------------- the trend in lambda


@dataclass(frozen=True)
class Trend:
    """How a per-seed quantity moves with lambda (:func:`trend`).

    Attributes:
        lambdas: the lambda values, increasing.
        means: the mean over seeds at each lambda.
        slope: mean over seeds of each seed's least-squares slope against lambda (per unit lambda).
        ci: 95 % percentile bootstrap interval of ``slope`` (both ends ``slope`` with one seed).
        p_value: two-sided sign-flip p of the per-seed slopes (1.0 with one seed).
        direction: ``"shrinks"`` (CI below 0 and p < :data:`ALPHA`), ``"grows"`` (above), else ``"flat"``.
        monotone: the means move the same way (or not at all) at every step of lambda.
        largest: the lambda with the largest mean.
    """

    lambdas: tuple[float, ...]
    means: tuple[float, ...]
    slope: float
    ci: tuple[float, float]
    p_value: float
    direction: str
    monotone: bool
    largest: float

    def text(self) -> str:
        """``shrinks (slope -0.021 per unit λ, 95 % CI [-0.030, -0.012], sign-flip p = 1e-05)``."""
        lo, hi = self.ci
        word = "flat (no trend shown)" if self.direction == "flat" else self.direction
        return (f"{word} (slope {self.slope:+.3f} per unit λ, 95 % CI [{lo:+.3f}, {hi:+.3f}], sign-flip p = "
                f"{self.p_value:.2g}" + ("" if self.monotone else "; not monotone") + ")")


def trend(values: np.ndarray, lambdas) -> Trend:
    """Classify how ``values`` (shape ``(seeds, len(lambdas))``, one row per seed) move as lambda rises.

    Each seed's values get their least-squares slope against lambda; the slopes are
    paired across lambda by construction (a seed is one set of draws), so their mean is
    tested against 0 with the sign-flip test and a bootstrap CI, as every paired
    difference of the report.
    """
    from quicr_traffic.stats import bootstrap_ci, sign_flip_test

    x = np.asarray(lambdas, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != x.size or x.size < 2 or np.any(np.diff(x) <= 0):
        raise ValueError(f"values must be (seeds, {x.size}) over increasing lambdas, got {v.shape} over {x.tolist()}")
    centred = x - x.mean()
    slopes = v @ centred / (centred @ centred)
    means = v.mean(axis=0)
    slope = float(slopes.mean())
    if slopes.size > 1:
        ci, p = bootstrap_ci(slopes), sign_flip_test(slopes)
    else:
        ci, p = (slope, slope), 1.0
    direction = "shrinks" if ci[1] < 0 and p < ALPHA else "grows" if ci[0] > 0 and p < ALPHA else "flat"
    steps = np.diff(means)
    return Trend(lambdas=tuple(float(l) for l in x), means=tuple(float(m) for m in means), slope=slope,
                 ci=(float(ci[0]), float(ci[1])), p_value=float(p), direction=direction,
                 monotone=bool(np.all(steps <= 0) or np.all(steps >= 0)), largest=float(x[int(np.argmax(means))]))


def shown(c) -> str:
    """``"above"`` / ``"below"`` when a paired difference's CI excludes 0 on that side with p < :data:`ALPHA`, else ``"tie"``."""
    if c.ci[0] > 0 and c.p_value < ALPHA:
        return "above"
    if c.ci[1] < 0 and c.p_value < ALPHA:
        return "below"
    return "tie"


def advantages(results: dict, n: int, rule: str, other: str) -> np.ndarray:
    """QUICR minus ``other`` per seed at each lambda of the sweep, shape ``(seeds, len(LAMBDAS))``."""
    f = results["sweep_final"]
    return np.stack([f[n, rule, lam, "quicr"] - f[n, rule, lam, other] for lam in LAMBDAS], axis=1)


# --------------------------------------------------------------------------- figures


def _ci(v: np.ndarray) -> tuple[float, float]:
    from quicr_traffic.stats import bootstrap_ci

    return bootstrap_ci(v) if v.size > 1 else (float(v.mean()), float(v.mean()))


def _figure(results: dict, budget: Budget, path: Path) -> None:
    from analysis.canvas import pyplot

    plt = pyplot()
    drivers = list(budget.runs)
    fig, axes = plt.subplots(len(drivers), 2, figsize=(12, 3.4 * len(drivers)), squeeze=False, sharey=True)
    x = np.arange(len(RULE_ORDER))
    width = 0.2
    colors = {"q": "tab:blue", "local": "tab:orange", "quicr": "tab:green", "dl": "tab:red"}
    for row, n in enumerate(drivers):
        for col, kind in enumerate(("final", "greedy")):
            ax = axes[row, col]
            for j, scheme in enumerate(SCHEMES):
                means, low, high = [], [], []
                for rule in RULE_ORDER:
                    v = results[kind][n, rule, scheme]
                    lo, hi = _ci(v)
                    means.append(v.mean())
                    low.append(v.mean() - lo)
                    high.append(hi - v.mean())
                ax.bar(x + (j - 1.5) * width, means, width, yerr=[low, high], capsize=2, color=colors[scheme],
                       label=SCHEME_LABELS[scheme])
            seeds, episodes = budget.runs[n]
            what = "ε-greedy training, last 10 % of episodes" if kind == "final" else "greedy (ε = 0) after training"
            ax.set_title(f"{n} drivers: {what}\n({seeds} seeds × {episodes} episodes; 95 % bootstrap CI)", fontsize=9)
            ax.set_xticks(x, [RULE_LABELS[r] for r in RULE_ORDER], fontsize=8)
            ax.set_ylim(0.4, 1.0)
            ax.grid(axis="y", alpha=0.3)
            if col == 0:
                ax.set_ylabel("final G / G*")
    axes[0, 0].legend(fontsize=8, loc="lower left", ncols=4)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: Colour, line style and marker of each QUICR − scheme line of the lambda figure (distinct styles, not colour alone).
_STYLES = {"q": ("tab:blue", "-", "o"), "local": ("tab:orange", "--", "s"), "dl": ("tab:red", ":", "^")}


def _lambda_figure(results: dict, budget: Budget, path: Path) -> None:
    """QUICR minus each other scheme (final ε-greedy G/G*, paired by seed) against lambda, per trace rule."""
    from analysis.canvas import pyplot

    plt = pyplot()
    drivers = list(budget.sweep)
    fig, axes = plt.subplots(len(drivers), len(SWEEP_RULES), figsize=(11, 3.8 * len(drivers)), squeeze=False,
                             sharey="row")
    for row, n in enumerate(drivers):
        seeds, episodes = budget.runs[n]
        for col, rule in enumerate(SWEEP_RULES):
            ax = axes[row, col]
            for other in OTHERS:
                color, style, marker = _STYLES[other]
                a = advantages(results, n, rule, other)
                means = a.mean(axis=0)
                cis = np.array([_ci(a[:, j]) for j in range(a.shape[1])])
                ax.errorbar(LAMBDAS, means, yerr=[means - cis[:, 0], cis[:, 1] - means], color=color, linestyle=style,
                            marker=marker, capsize=3, label=f"QUICR − {SCHEME_LABELS[other]}")
                ax.annotate(SCHEME_LABELS[other], (LAMBDAS[0], means[0]), xytext=(-6, 0), textcoords="offset points",
                            ha="right", va="center", fontsize=8, color=color)
                if rule == "td_lambda":
                    mc = results["final"][n, "monte_carlo", "quicr"] - results["final"][n, "monte_carlo", other]
                    lo, hi = _ci(mc)
                    ax.errorbar([1.05], [mc.mean()], yerr=[[mc.mean() - lo], [hi - mc.mean()]], color=color,
                                marker=marker, markerfacecolor="white", capsize=3, linestyle="none",
                                label="Monte Carlo (at λ = 1.05)" if other == OTHERS[-1] else None)
            ax.axhline(0.0, color="0.5", linewidth=0.8)
            ax.set_xticks(LAMBDAS, [f"{lam:g}" for lam in LAMBDAS])
            ax.set_xlim(-0.2, 1.12)
            ax.set_xlabel("λ (0: one-step bootstrapping)")
            ax.set_title(f"{n} drivers, {SWEEP_LABELS[rule]} ({seeds} seeds × {episodes} episodes)", fontsize=9)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel("QUICR − scheme, final G / G*")
            ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------- section


def _cell(values: np.ndarray) -> str:
    if values.size < 2:
        return f"{values.mean():.3f}"
    lo, hi = _ci(values)
    return f"{values.mean():.3f} [{lo:.3f}, {hi:.3f}]"


def _holds(c) -> bool:
    """A paired advantage counts as shown when its 95 % CI lies above 0 and the sign-flip p < :data:`ALPHA`."""
    return shown(c) == "above"


def _compare(a: np.ndarray, b: np.ndarray):
    """:func:`quicr_traffic.stats.paired_comparison`, or None with fewer than 2 seeds."""
    from quicr_traffic.stats import paired_comparison

    return paired_comparison(a, b) if a.size > 1 else None


def _text(c) -> str:
    return "n = 1: no test" if c is None else c.text()


def _learned_and_settled(results: dict, n: int, rule: str, level: float):
    """QUICR's learned test under ``rule`` at ``n`` drivers, and rule 1's note on
    the *holds* verdict (:func:`analysis.curves.settle` over the four schemes; "" when none is still rising)."""
    from analysis import curves

    final, half = results["final"], results.get("half", {})
    learned = curves.learned("QUICR", final[n, rule, "quicr"], level)
    finals = {sc: final[n, rule, sc] for sc in SCHEMES}
    halves = {sc: half[n, rule, sc] for sc in SCHEMES if (n, rule, sc) in half}
    _, note = curves.settle(lambda f: all(_holds(_compare(f["quicr"], f[o])) for o in OTHERS), finals, halves)
    return learned, note


def _episodes(results: dict, n: int) -> int:
    """The episodes of the runs at ``n`` drivers, read off their stored curves."""
    return next(c.size for (m, *_), c in results["curves"].items() if m == n)


def budget_lines(results: dict, budget: Budget) -> list[str]:
    """Rule 1's budget test of every (rule, scheme), per driver count: final minus the final at half the budget."""
    from analysis import curves

    half = results.get("half", {})
    if not half:
        return ["*Rule 1's budget test: the stored results predate it (no finals at half the budget).*", ""]
    drivers = list(budget.runs)
    lines = [f"**Rule 1's budget test** (each seed's final minus its final at half the budget, paired over seeds, mean "
             f"[95 % CI]; **still rising** when the CI lies above +{curves.MARGIN}):", "",
             "| rule | scheme | " + " | ".join(f"{n} drivers" for n in drivers) + " |",
             "|---|---|" + "---|" * len(drivers)]
    for rule in RULE_ORDER:
        for scheme in SCHEMES:
            cells = []
            for n in drivers:
                key = (n, rule, scheme)
                if key not in half or results["final"][key].size < 2:
                    cells.append("–")
                    continue
                c = curves.compare(results["final"][key], half[key])
                cells.append(f"{c.difference:+.3f} [{c.ci[0]:+.3f}, {c.ci[1]:+.3f}]"
                             + (" **still rising**" if curves.rising(results["final"][key], half[key]) else ""))
            lines.append(f"| {RULE_LABELS[rule]} | {SCHEME_LABELS[scheme]} | " + " | ".join(cells) + " |")
    return lines + [""]


def _reduction_lines(results: dict, budget: Budget) -> list[str]:
    """What lambda = 0 and lambda = 1 reduce to, checked on the study's own runs."""
    lines = []
    digests, sweep = results.get("digests", {}), results.get("sweep_digests", {})
    for n in budget.sweep:
        pairs = [(rule, scheme) for rule in SWEEP_RULES for scheme in SCHEMES
                 if (n, rule, 0.0, scheme) in sweep and (n, ONE_STEP[rule], scheme) in digests]
        if not pairs:
            continue
        differ = [f"{SWEEP_LABELS[r]} {SCHEME_LABELS[s]}" for r, s in pairs
                  if sweep[n, r, 0.0, s] != digests[n, ONE_STEP[r], s]]
        lines.append(
            f"- λ = 0 at {n} drivers: {len(pairs) - len(differ)} of {len(pairs)} (rule, scheme) runs reproduce their "
            "one-step rule (Sarsa(λ) → Sarsa(0), Watkins Q(λ) → TD(0) Q) bit for bit: the same SHA-256 of the final "
            "Q-tables, every episode's final occupancy and every greedy evaluation"
            + (f"; these differ: {', '.join(differ)}." if differ else "."))
        same = [s for s in SCHEMES if sweep.get((n, "td_lambda", 1.0, s)) == digests.get((n, "monte_carlo", s))]
        firsts, compared = [], []
        for s in SCHEMES:
            a, b = results["sweep_curves"][n, "td_lambda", 1.0, s], results["curves"][n, "monte_carlo", s]
            where = np.flatnonzero(a != b)
            firsts.append(f"{SCHEME_LABELS[s]} at episode {where[0] + 1}" if where.size else
                          f"{SCHEME_LABELS[s]} at no episode")
            c = _compare(results["sweep_final"][n, "td_lambda", 1.0, s], results["final"][n, "monte_carlo", s])
            compared.append((s, c))
        ties = [s for s, c in compared if c is not None and shown(c) == "tie"]
        lines.append(
            f"- λ = 1 at {n} drivers: Sarsa(1) and Monte Carlo are the same update in exact arithmetic (the errors "
            "telescope; `tests/test_learning_rules.py::test_sarsa_lambda_one_is_every_visit_monte_carlo`), but they "
            f"sum it in different float orders. Here {len(same)} of {len(SCHEMES)} runs coincide bit for bit; the "
            f"two rules' seed-mean G/G* first differs for {', '.join(firsts)} (docs/learning-rules.md: a last-bit "
            "difference in Q decides a tie, and the runs part there; `tests/analysis/test_rules_study.py` checks the "
            "tables agree to 1e-12 while the actions do). Final Sarsa(1) − Monte Carlo, paired: "
            + "; ".join(f"{SCHEME_LABELS[s]} {_text(c)}" for s, c in compared)
            + f" ({len(ties)} of {len(compared)} not distinguishable from 0). So they are compared as two rules; "
            "Monte Carlo is the clean non-bootstrapping end.")
    return lines


def _sweep_lines(results: dict, budget: Budget, base) -> tuple[list[str], list[str]]:
    """The sweep's tables (first) and its verdict bullets (second)."""
    from analysis.curves import MIN_SEEDS

    if not budget.sweep:
        return [], []
    problem, _ = problem_for(budget.sweep[0])
    horizon = problem.horizon
    full_episodes = "/".join(str(e) for e in sorted({e for _, e in FULL.runs.values()}))
    lines = [
        "**The λ sweep: is QUICR's lead largest with one-step bootstrapping?** The seed's account of DL's weakness "
        "(its Sec. 3.4) is that DL's values, not aligned through time, \"get propagated back to previous states "
        "through Q-learning\": a mechanism through bootstrapping, which predicts that QUICR's lead over DL is largest "
        "under one-step bootstrapping and shrinks as λ → 1. The main study's λ-rules do not test that cleanly: with "
        f"λ = {base.lam:g} and T = {horizon} the last step's error reaches the first step's entry with weight "
        f"λ^{horizon - 1} = {base.lam ** (horizon - 1):.3f} (0 under a one-step rule, 1 under Monte Carlo). Here λ runs "
        f"over {', '.join(f'{lam:g}' for lam in LAMBDAS)} under Sarsa(λ) (λ = 0 is Sarsa(0); λ = 1 is Monte Carlo "
        "in exact arithmetic) and Watkins Q(λ) (λ = 0 is TD(0) Q-learning; at λ = 1 its traces are still cut at "
        "every non-greedy action, so it still bootstraps there), at "
        + ", ".join(f"{n} drivers ({budget.runs[n][0]} seeds × {budget.runs[n][1]} episodes)" for n in budget.sweep)
        + f", with the draws of the runs above; the λ = {base.lam:g} runs are the main study's. A trend is each seed's "
        "least-squares slope of QUICR − scheme against λ, the slopes' mean with a 95 % bootstrap CI and sign-flip p: "
        f"*shrinks* / *grows* when the CI excludes 0 on that side and p < {ALPHA}, else *flat (no trend shown)*; "
        "*not monotone* when the means do not move one way at every step of λ. A lead over DL that shrinks with λ "
        "is what the mechanism predicts, but it does not single the mechanism out: anything that lets DL gain more "
        "than QUICR from longer traces would do the same. The mechanism's three predictions for QUICR − DL, each "
        "paired by seed: the lead is larger with one-step bootstrapping at the ends (the sweep's λ = 0 against its "
        "λ = 1, under either rule), it *shrinks* with λ, and it is largest at λ = 0 (significantly "
        "above every other λ). Verdict: **consistent** when all three are shown, **not consistent** when one is "
        "contradicted (whatever the others show), **partly consistent** when some are shown and none is "
        "contradicted, **no verdict** when nothing is "
        f"distinguishable or the budget is below rule 1's ({MIN_SEEDS} seeds, the full {full_episodes} "
        "episodes); *borderline* marks a "
        "supporting test with 0.01 ≤ p < 0.05.",
        "",
        f"![QUICR minus each scheme against λ](figures/{LAMBDA_FIGURE})",
        "",
        "*QUICR minus each other scheme (final ε-greedy G/G*, paired by seed; bars: 95 % bootstrap CI) against λ; "
        "hollow markers at λ = 1.05: Monte Carlo.*",
        "",
        "| drivers | rule | QUICR − | " + " | ".join(f"λ = {lam:g}" for lam in LAMBDAS) + " | trend in λ | "
        "λ = 1 minus λ = 0 |",
        "|---|---|---|" + "---|" * len(LAMBDAS) + "---|---|",
    ]
    trends: dict = {}
    for n in budget.sweep:
        for rule in SWEEP_RULES:
            for other in OTHERS:
                a = advantages(results, n, rule, other)
                t = trends[n, rule, other] = trend(a, LAMBDAS)
                lines.append(f"| {n} | {SWEEP_LABELS[rule]} | {SCHEME_LABELS[other]} | "
                             + " | ".join(_cell(a[:, j]) for j in range(len(LAMBDAS)))
                             + f" | {t.text()} | {_text(_compare(a[:, -1], a[:, 0]))} |")
    lines.append("")

    # The clean contrast: Sarsa(0) (one-step, on-policy) against Monte Carlo (on-policy, no bootstrapping).
    final = results["final"]
    lines += ["**The clean contrast: Sarsa(0) against Monte Carlo.** Both are on-policy and differ only in "
              "bootstrapping (Sarsa(λ) with λ = 0 and, in exact arithmetic, λ = 1). QUICR − scheme under each, and "
              "the difference Sarsa(0) − Monte Carlo of those per-seed advantages:", "",
              "| drivers | QUICR − | Sarsa(0) | Monte Carlo | Sarsa(0) − Monte Carlo | QUICR's lead under Sarsa(0) |",
              "|---|---|---|---|---|---|"]
    clean: dict = {}
    for n in budget.runs:
        for other in OTHERS:
            a0 = final[n, "sarsa", "quicr"] - final[n, "sarsa", other]
            a1 = final[n, "monte_carlo", "quicr"] - final[n, "monte_carlo", other]
            c = clean[n, other] = _compare(a0, a1)
            word = "no test" if c is None else {"above": "larger", "below": "smaller", "tie": "not distinguishable"}[
                shown(c)]
            lines.append(f"| {n} | {SCHEME_LABELS[other]} | {_cell(a0)} | {_cell(a1)} | {_text(c)} | {word} |")
    lines.append("")

    bullets, mechanism_rows = [], []
    for n in budget.sweep:
        for rule in SWEEP_RULES:
            parts = [f"over {SCHEME_LABELS[o]}, {trends[n, rule, o].text()}" for o in OTHERS]
            bullets.append(f"- {n} drivers, {SWEEP_LABELS[rule]}, QUICR's lead as λ rises from 0 to 1: "
                           + "; ".join(parts) + ".")
        for rule in SWEEP_RULES:
            mechanism_rows.append(_settled_mechanism_row(results, budget, n, rule, trends[n, rule, "dl"]))
        c = clean.get((n, "dl"))
        if c is not None:
            # Two contrasts of one-step against no bootstrapping: the main study's separate Sarsa(0) and Monte
            # Carlo runs, and the sweep's own Sarsa(λ) at λ = 0 and λ = 1 (Monte Carlo in exact arithmetic only).
            a = advantages(results, n, "td_lambda", "dl")
            sweep = _compare(a[:, 0], a[:, -1])
            said = {"above": "larger", "below": "smaller", "tie": "not distinguishable"}
            agree = sweep is not None and shown(sweep) == shown(c)
            bullets.append(
                f"- {n} drivers, QUICR − DL under one-step bootstrapping against none: "
                f"{said[shown(c)]} under Sarsa(0) than under Monte Carlo ({c.text()})"
                + (f"; {said[shown(sweep)]} at the sweep's Sarsa(λ = 0) than at its λ = 1 ({sweep.text()}); λ = 1 "
                   f"is Monte Carlo in exact arithmetic, yet its QUICR − DL is {a[:, -1].mean():+.3f} against Monte "
                   f"Carlo's {float(np.mean(final[n, 'monte_carlo', 'quicr'] - final[n, 'monte_carlo', 'dl'])):+.3f}"
                   if sweep is not None else "")
                + (". The two contrasts agree." if agree else
                   ". The two contrasts do not agree, so neither settles the mechanism." if sweep is not None else "."))
        words = {"above": "larger under Sarsa(0) than under Monte Carlo", "below": "smaller under Sarsa(0) than under "
                 "Monte Carlo", "tie": "not distinguishable between Sarsa(0) and Monte Carlo"}
        others = [f"over {SCHEME_LABELS[o]} is {words[shown(clean[n, o])]} ({clean[n, o].text()})"
                  for o in OTHERS if o != "dl" and clean.get((n, o)) is not None]
        bullets.append(f"- {n} drivers, beyond DL (the seed's mechanism predicts nothing here): QUICR's lead "
                       + "; ".join(others) + ".")
        near = []
        for o in OTHERS:
            a = advantages(results, n, "td_lambda", o)
            mc = final[n, "monte_carlo", "quicr"] - final[n, "monte_carlo", o]
            c_mc, c_0 = _compare(a[:, LAMBDAS.index(base.lam)], mc), _compare(a[:, LAMBDAS.index(base.lam)], a[:, 0])
            if c_mc is None:
                continue
            near.append(f"{SCHEME_LABELS[o]}: {'indistinguishable from' if shown(c_mc) == 'tie' else 'distinguishable from'}"
                        f" Monte Carlo's ({c_mc.text()}), {'indistinguishable from' if shown(c_0) == 'tie' else 'distinguishable from'}"
                        f" Sarsa(0)'s ({c_0.text()})")
        if near:
            bullets.append(f"- {n} drivers, is λ = {base.lam:g} close to Monte Carlo? QUICR's lead under Sarsa("
                           f"{base.lam:g}) against " + "; ".join(near) + ".")
    return lines, mechanism_table(mechanism_rows) + bullets


def _lambda_list(lams: list[float]) -> str:
    return ", ".join(f"{lam:g}" for lam in lams)


#: Not a sentence of the seed: the prediction this project reads from its Sec. 3.4 account of DL (hence the name).
MECHANISM = ("(this project's reading of seed Sec. 3.4, not a sentence of the seed) QUICR's lead over DL is largest "
             "under one-step bootstrapping and shrinks as λ → 1")


def mechanism_table(rows: list[str]) -> list[str]:
    """The mechanism's claim rows (:func:`_mechanism_row`) as one table, which the report's verdict table gathers."""
    return ["| drivers | trace rule | seed's claim | measured here | verdict |", "|---|---|---|---|---|", *rows, ""]


def _settled_mechanism_row(results: dict, budget: Budget, n: int, rule: str, t: Trend) -> str:
    """:func:`_mechanism_row` under rule 1's budget test: read again with every still-rising sweep run of QUICR and
    DL raised by its second-half gain once more (:func:`analysis.curves.extended`), and withheld where that changes
    the verdict."""
    from analysis import curves

    row = _mechanism_row(results, budget, n, rule, t)
    half = results.get("sweep_half", {})
    keys = [(n, rule, lam, sc) for lam in LAMBDAS for sc in ("quicr", "dl") if (n, rule, lam, sc) in half]
    up = [k for k in keys if curves.rising(results["sweep_final"][k], half[k])]
    if not up:
        return row
    extended = dict(results, sweep_final={k: (curves.extended(v, half[k]) if k in up else v)
                                          for k, v in results["sweep_final"].items()})
    again = _mechanism_row(extended, budget, n, rule, trend(advantages(extended, n, rule, "dl"), LAMBDAS))
    head, evidence, verdict = row.rsplit(" | ", 2)
    verdict = verdict.rstrip(" |")
    named = " and ".join(f"{SCHEME_LABELS[sc]} at λ = {lam:g}" for _, _, lam, sc in up)
    was = again.rsplit(" | ", 1)[1].rstrip(" |")
    if was == verdict:
        return f"{head} | {evidence}; rule 1 (budget): {named} still rising, the verdict stands with its gain once more | {verdict} |"
    return (f"{head} | {evidence}; rule 1 (budget): not settled, {named} still rising: at the budget the rule gives "
            f"{verdict.replace('*', '')}, with its gain once more {was.replace('*', '')} | **no verdict** |")


def _mechanism_row(results: dict, budget: Budget, n: int, rule: str, t: Trend) -> str:
    """The verdict on the seed's mechanism for QUICR − DL under one trace rule at ``n`` drivers.

    The mechanism predicts three things, each tested paired by seed: the lead at the ends is larger
    with one-step bootstrapping (the sweep's λ = 0 against its λ = 1, under either rule), it shrinks as λ rises (:func:`trend`), and it is largest at λ = 0 (above every other
    λ). **consistent**: all three shown; **not consistent**: one contradicted (the ends the other way,
    a growing trend, or some λ > 0 significantly above λ = 0), whatever the others show; **partly
    consistent**: some shown, none contradicted; **no verdict**: none shown or contradicted, or fewer
    seeds or episodes than rule 1 asks.
    """
    from analysis.curves import MIN_SEEDS

    seeds, episodes = budget.runs[n]
    a = advantages(results, n, rule, "dl")
    versus = {lam: _compare(a[:, j], a[:, 0]) for j, lam in enumerate(LAMBDAS) if j > 0}  # lead(λ) − lead(0)
    # Both rules' ends come from the sweep itself (its λ = 0 and λ = 1 runs), so the two rows use one contrast;
    # the main study's separate Sarsa(0) and Monte Carlo runs are the contrast table above.
    ends, ends_name = _compare(a[:, 0], a[:, -1]), f"λ = 0 − λ = {LAMBDAS[-1]:g}"
    if ends is None:
        return f"| {n} | {SWEEP_LABELS[rule]} | {MECHANISM} | one seed, no test | **no verdict** |"
    below0 = [lam for lam, c in versus.items() if shown(c) == "below"]
    above0 = [lam for lam, c in versus.items() if shown(c) == "above"]
    if t.largest == 0.0:
        peak = "largest at λ = 0" + (", significantly above every other λ" if len(below0) == len(versus) else
                                      f", significantly above λ = {_lambda_list(below0)} only" if below0 else
                                      ", but not significantly above any other λ")
    else:
        # "by rule 2: contradicted" marks a test against the prediction, on which a not consistent word rests
        # (the verdict table's multiplicity count reads it, as it does every section's).
        peak = (f"largest at λ = {t.largest:g}, not at λ = 0 ({versus[t.largest].text()} against λ = 0"
                + (", by rule 2: contradicted" if shown(versus[t.largest]) == "above" else ", not distinguishable")
                + ")")
    if above0:
        peak += f"; significantly larger than at λ = 0 at λ = {_lambda_list(above0)}"
    supports = [shown(ends) == "above", t.direction == "shrinks", len(below0) == len(versus)]
    contradicts = [shown(ends) == "below", t.direction == "grows", bool(above0)]
    borderline = [name for name, ok, p in (("ends", supports[0], ends.p_value), ("trend", supports[1], t.p_value))
                  if ok and p >= 0.01]
    if seeds < MIN_SEEDS or episodes < FULL.runs.get(n, (0, episodes))[1]:
        verdict = f"**no verdict** (rule 1: {seeds} seeds × {episodes} episodes)"
    elif all(supports):
        verdict = "**consistent**"
    elif any(contradicts):
        # A prediction the data contradict fails the mechanism, whatever the others show.
        verdict = "**not consistent**"
    elif any(supports):
        verdict = "**partly consistent**"
    else:
        verdict = "**no verdict** (nothing distinguishable)"
    evidence = (f"the ends, {ends_name}: {ends.text()}" + (", by rule 2: contradicted" if contradicts[0] else "")
                + f"; the trend {t.text()}" + (", by rule 2: contradicted" if contradicts[1] else "")
                + f"; the lead is {peak}"
                + (f"; borderline (0.01 ≤ p < 0.05): {', '.join(borderline)}" if borderline else ""))
    return f"| {n} | {SWEEP_LABELS[rule]} | {MECHANISM} | {evidence} | {verdict} |"


def write_section(results: dict, budget: Budget, figures: Path, quick: bool) -> str:
    """The markdown section (figures written to ``figures``)."""
    from analysis.text import p_floor

    _figure(results, budget, figures / FIGURE)
    if budget.sweep:
        _lambda_figure(results, budget, figures / LAMBDA_FIGURE)
    final, greedy = results["final"], results["greedy"]
    drivers = list(budget.runs)
    problem, base = problem_for(drivers[0])
    runs = ", ".join(f"{n} drivers: {s} seeds × {e} episodes" for n, (s, e) in budget.runs.items())
    evals = ", ".join(f"every {max(1, e // budget.eval_points)} episodes at {n}" for n, (_, e) in budget.runs.items())
    command = "python -m analysis.rules_study" + (" --quick" if quick else "")
    timing = ", ".join(f"{results['seconds'][n]:.0f} s at {n} drivers" for n in drivers)
    sweep_timing = ", ".join(f"{results['sweep_seconds'][n]:.0f} s at {n}" for n in budget.sweep
                             if n in results.get("sweep_seconds", {}))
    lines = [START, title("rules", "The learning rules: does QUICR's advantage survive Sarsa, Q(λ), TD(λ) and Monte Carlo?"), ""]
    if quick:
        lines += ["*Quick budget (a smoke run): the numbers below are not the study's.*", ""]
    lines += [
        "The seed's last sentence claims that QUICR-learning \"extends to TD(λ), Sarsa-learning and Monte Carlo "
        "estimation\". Here the four reward schemes learn under each of the five rules of `[learning] rule` "
        f"(TD(0) Q-learning `q`, `sarsa`, Watkins's `q_lambda` and Sarsa(λ) `td_lambda` with λ = {base.lam:g}, "
        "constant-α `monte_carlo`) on the abstract multi-step model with traffic_50's settings "
        f"({problem.m} roads, horizon {problem.horizon}, ε = {base.epsilon:g}, α = {base.alpha:g}, capacities scaled "
        "with the drivers); then λ is swept under both trace rules.",
        "",
        f"Budget: {runs}. A seed's value is its mean G/G* over the last 10 % of training episodes (with ε-greedy "
        f"exploration, as `summary.csv`); *greedy* is the mean of {budget.eval_episodes} greedy (ε = 0) episodes "
        f"without updates after the last training episode (`[learning] eval_every`, {evals}). Cells: mean over seeds "
        "[95 % percentile bootstrap CI]. The seeds are common random numbers (the same draws under every scheme, "
        "rule and λ), so every test below is paired by seed: the difference's 95 % bootstrap CI and the two-sided "
        "sign-flip p (`quicr_traffic.stats.paired_comparison`). Many tests are printed and none is corrected for "
        "multiplicity (the verdict table's Holm correction covers this section's claims); "
        + ", ".join(f"{n} drivers: {p_floor(s)}" for n, (s, _) in budget.runs.items()) + ".",
        "",
        f"![final G/G* per scheme and rule](figures/{FIGURE})",
        "",
        "*Final G/G* of each scheme under each rule: left, the ε-greedy training episodes' last 10 %; right, greedy "
        "(ε = 0) play after training; bars: 95 % bootstrap CI over seeds.*",
        "",
        f"Produced by `{command}` ({timing}" + (f"; λ sweep {sweep_timing}" if sweep_timing else "")
        + ", one process).",
        "",
    ]
    header = "| rule | scheme | " + " | ".join(f"{n}: ε-greedy | {n}: greedy" for n in drivers) + " |"
    lines += [header, "|" + "---|" * (2 + 2 * len(drivers))]
    for rule in RULE_ORDER:
        for scheme in SCHEMES:
            cells = []
            for n in drivers:
                cells += [_cell(final[n, rule, scheme]), _cell(greedy[n, rule, scheme])]
            lines.append(f"| {RULE_LABELS[rule]} | {SCHEME_LABELS[scheme]} | " + " | ".join(cells) + " |")
    lines.append("")

    # QUICR against each other scheme, per rule.
    lines += budget_lines(results, budget)
    lines += ["**Does QUICR's advantage hold under each rule?** QUICR minus each other scheme, paired by seed "
              "(ε-greedy final performance). Rule for a verdict: *holds* when the difference's CI lies above 0 "
              f"and p < {ALPHA} against all three schemes and QUICR has learned under the rule (rule 2's learned "
              "test of the Scope: its final above the exact random level); "
              "otherwise the verdict names the schemes it is not shown against, or says that QUICR has not learned "
              "(its final significantly below the random level); where its learned test cannot decide "
              "(a CI straddling 0), **no verdict**, marked degenerate; "
              "rule 1 reads it again with every still-rising scheme's gain once more, and gives **no verdict** where "
              "that changes it.", ""]
    lines += ["| drivers | seed's claim: QUICR's advantage holds under the rule | QUICR − global Q | QUICR − local "
              "| QUICR − DL | QUICR's learned test (final − random level); rule 1 | verdict |",
              "|---|---|---|---|---|---|---|"]
    verdicts: dict[tuple[int, str], list[str]] = {}
    for n in drivers:
        level = random_level(n)
        for rule in RULE_ORDER:
            cmp = {other: _compare(final[n, rule, "quicr"], final[n, rule, other]) for other in OTHERS}
            if any(c is None for c in cmp.values()):
                lines.append(f"| {n} | {RULE_LABELS[rule]} | – | – | – | – | one seed: no test |")
                continue
            lost = [SCHEME_LABELS[o] for o, c in cmp.items() if not _holds(c)]
            learned, note = _learned_and_settled(results, n, rule, level)
            verdicts[n, rule] = lost
            if note.startswith("rule 1 (budget): not settled"):
                verdict = "**no verdict**"
            elif learned.decided is False:
                verdict = "not shown: QUICR has not learned" + (f" (nor against {', '.join(lost)})" if lost else "")
                verdicts[n, rule] = lost or ["QUICR has not learned"]
            elif learned.decided is None:
                # curves.favoured's rule: a learned test that cannot decide withholds the verdict (degenerate).
                verdict = ("**no verdict** (degenerate: QUICR's learned test cannot decide)"
                           + (f"; not shown against {', '.join(lost)}" if lost else ""))
                verdicts[n, rule] = lost or ["QUICR's learned test cannot decide"]
            else:
                verdict = "holds" if not lost else "not shown against " + ", ".join(lost)
            test = learned.text().split("? ", 1)[1]
            lines.append(f"| {n} | {RULE_LABELS[rule]} | " + " | ".join(cmp[o].text() for o in OTHERS)
                         + f" | {test}{'; ' + note if note else ''} | {verdict} |")
    lines.append("")

    # QUICR − DL under each rule against TD(0) Q-learning.
    lines += ["**QUICR − DL under each rule, against TD(0) Q-learning.** The gap (QUICR − DL per seed) under each "
              "rule against the gap under the seed's TD(0), paired by seed (the same draws), and DL itself under "
              "each rule against DL under TD(0). TD(0) Q against Monte Carlo changes two things at once (the max "
              "over actions and the bootstrapping); the λ sweep below separates them.", ""]
    lines += ["| drivers | rule | QUICR − DL gap | gap(rule) − gap(TD(0)) | DL(rule) − DL(TD(0)) |", "|---|---|---|---|---|"]
    mc_lines = []
    for n in drivers:
        gap0 = final[n, "q", "quicr"] - final[n, "q", "dl"]
        for rule in RULE_ORDER:
            gap = final[n, rule, "quicr"] - final[n, rule, "dl"]
            if gap.size < 2:
                continue
            if rule == "q":
                lines.append(f"| {n} | {RULE_LABELS[rule]} | {_cell(gap)} | – | – |")
                continue
            dgap = _compare(gap, gap0)
            ddl = _compare(final[n, rule, "dl"], final[n, "q", "dl"])
            lines.append(f"| {n} | {RULE_LABELS[rule]} | {_cell(gap)} | {dgap.text()} | {ddl.text()} |")
            if rule == "monte_carlo":
                mc_lines.append((n, gap0, gap, dgap))
    lines.append("")

    sweep_tables, sweep_bullets = _sweep_lines(results, budget, base)
    lines += sweep_tables
    reductions = _reduction_lines(results, budget)
    if reductions:
        lines += ["**What λ = 0 and λ = 1 reduce to, on these runs.**", ""] + reductions + [""]

    lines += ["**Verdicts.**", ""]
    for n in drivers:
        held = [RULE_LABELS[r] for r in RULE_ORDER if verdicts.get((n, r)) == []]
        failed = {RULE_LABELS[r]: verdicts[n, r] for r in RULE_ORDER if verdicts.get((n, r))}
        text = f"- {n} drivers: QUICR's advantage over all three other schemes holds under "
        text += (", ".join(held) if held else "no rule")
        if failed:
            text += "; it is not shown under " + "; ".join(f"{r} (against {', '.join(o)})" for r, o in failed.items())
        lines.append(text + ".")
    for n, gap0, gap, dgap in mc_lines:
        what = {"below": "smaller under Monte Carlo than under TD(0) Q", "above": "larger under Monte Carlo than under "
                "TD(0) Q", "tie": "not distinguishable between Monte Carlo and TD(0) Q"}[shown(dgap)]
        lines.append(f"- {n} drivers, DL under Monte Carlo: the QUICR − DL gap is {gap.mean():+.3f} under Monte Carlo "
                     f"against {gap0.mean():+.3f} under TD(0) Q, {what} (difference {dgap.text()}); this contrast "
                     "mixes on- and off-policy targets with bootstrapping, so the mechanism is read from the sweep.")
    lines += sweep_bullets
    for n in drivers:
        held, lost = [], []
        for rule in RULE_ORDER:
            if greedy[n, rule, "quicr"].size < 2:
                continue
            cmp = [_compare(greedy[n, rule, "quicr"], greedy[n, rule, o]) for o in OTHERS]
            (held if all(_holds(c) for c in cmp) else lost).append(RULE_LABELS[rule])
        drop = {SCHEME_LABELS[sc]: np.mean([greedy[n, r, sc].mean() - final[n, r, sc].mean() for r in RULE_ORDER])
                for sc in SCHEMES}
        lines.append(
            f"- {n} drivers, greedy (ε = 0) policies: QUICR beats all three others (same rule as above) under "
            f"{', '.join(held) or 'no rule'}" + (f", not under {', '.join(lost)}" if lost else "")
            + ". Greedy minus ε-greedy, mean over rules: "
            + ", ".join(f"{k} {v:+.3f}" for k, v in drop.items()) + ".")
    local_drop = {n: [_compare(greedy[n, r, "local"], final[n, r, "local"]) for r in RULE_ORDER] for n in drivers}
    if all(c is not None and shown(c) == "below" for cs in local_drop.values() for c in cs):
        lines.append("- Local Q's greedy policy is worse than its ε-greedy play under every rule at every driver count "
                     "(paired by seed, each CI below 0 with p < 0.05). Conjecture (this report's, not tested here): its "
                     "selfish policy crowds the drivers onto the same roads, and exploration spreads a few of them.")
    else:
        worse = sum(c is not None and shown(c) == "below" for cs in local_drop.values() for c in cs)
        lines.append(f"- Local Q's greedy policy is shown worse than its ε-greedy play in {worse} of "
                     f"{sum(len(cs) for cs in local_drop.values())} (drivers, rule) cells.")
    from analysis import curves

    half = results.get("half", {})
    for n in drivers:
        keys = [(n, r, sc) for r in RULE_ORDER for sc in SCHEMES if (n, r, sc) in half]
        if not keys:
            continue
        up = [k for k in keys if curves.rising(final[k], half[k])]
        lines.append(f"- Rule 1's budget test at {n} drivers (table above): {len(up)} of {len(keys)} (rule, scheme) "
                     "pairs still rising" + (": " + ", ".join(f"{SCHEME_LABELS[sc]} under {RULE_LABELS[r]}"
                                                              for _, r, sc in up) if up else "") + ".")
    lines += _ring_lines(results.get("ring"))
    lines += ["", END]
    return "\n".join(lines) + "\n"


def _ring_lines(ring: dict | None) -> list[str]:
    import pandas as pd

    from quicr_traffic.stats import EXACT_LIMIT

    seeds, episodes, every, per_point = RING_CHECK
    if ring is None:
        return ["", "*SUMO ring spot check: not run in this budget* (`--quick` skips it).", ""]
    if ring.get("seconds") is None:
        timed = "resumed from stored runs, not timed"
    else:
        load = ring.get("load")
        timed = (f"{ring['seconds']:.0f} s of one process" + (
            f", 1-minute load average {load:.1f} on the machine's {os.cpu_count()} cores when it finished"
            if load is not None else ""))
    lines = ["", "**SUMO ring spot check (one non-TD(0) rule on real traffic).** The 9-lane SUMO ring at 50 drivers "
             f"(`scenarios/sumo_ring.toml`, calibrated utility), QUICR and DL under TD(0) and under Monte Carlo, "
             f"{seeds} seeds × {episodes} episodes, greedy evaluation every {every} episodes ({per_point} real SUMO "
             f"episodes with ε = 0 and no updates), {timed}. Final = last 10 % of "
             "training episodes; *SUMO-measured* is SUMO's measured utility over the measured optimum "
             f"(section {number('ring')}). Mean ± sd over the seeds.", "",
             "| rule | scheme | greedy G/G* before training | model G/G* (ε-greedy) | greedy G/G* | "
             "SUMO-measured (ε-greedy) |", "|---|---|---|---|---|---|"]
    for rule in RING_RULES:
        for _, row in ring[rule].iterrows():
            lines.append(
                f"| {RULE_LABELS[rule]} | {SCHEME_LABELS[row['algorithm']]} | {row['greedy_untrained']:.3f} | "
                f"{row['final_performance_mean']:.3f} ± "
                f"{row['final_performance_std']:.3f} | {row['greedy_final_mean']:.3f} ± {row['greedy_final_std']:.3f} "
                f"| {row['final_measured_mean']:.3f} ± {row['final_measured_std']:.3f} |")
    rows = pd.concat([ring[r] for r in RING_RULES])
    lo, hi = f"{rows['greedy_untrained'].min():.3f}", f"{rows['greedy_untrained'].max():.3f}"
    before = lo if lo == hi else lo + "–" + hi
    after = f"{rows['greedy_final_mean'].min():.3f}–{rows['greedy_final_mean'].max():.3f}"
    if rows["greedy_final_mean"].min() > rows["greedy_untrained"].max():
        learned = (f"On the ring, every (rule, scheme) pair's greedy G/G* rose from {before} before training (the same "
                   f"draws, all-zero Q) to {after} after {episodes} episodes: Monte Carlo, like TD(0), learns on real "
                   "SUMO traffic.")
    else:
        stuck = [f"{RULE_LABELS[r]} {SCHEME_LABELS[a]}" for r in RING_RULES for a, g, u in
                 ring[r][["algorithm", "greedy_final_mean", "greedy_untrained"]].itertuples(index=False) if g <= u]
        learned = (f"On the ring, greedy G/G* went from {before} before training to {after} after {episodes} episodes; "
                   f"not above its untrained level: {', '.join(stuck) or 'none, but the ranges overlap'}.")
    floor = 2 / 2 ** seeds if seeds <= EXACT_LIMIT else None
    lines += ["", learned + (f" With {seeds} seeds the smallest two-sided sign-flip p is {floor:.2g}, so no "
              "comparison of QUICR with DL here can reach p < 0.05; the abstract study above is where the verdicts "
              "come from." if floor is not None and floor >= ALPHA else "")]
    return lines


def save(results: dict, path: Path) -> None:
    """Keep a finished study's per-seed values, so the section can be rewritten without rerunning it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {}
    for kind in (*PER_RUN, *(f"sweep_{k}" for k in PER_RUN)):
        for key, v in results.get(kind, {}).items():
            arrays["|".join([kind, *map(str, key)])] = np.asarray(v)
    for kind in ("seconds", "sweep_seconds"):
        arrays.update({f"{kind}|{n}": np.array(s) for n, s in results.get(kind, {}).items()})
    np.savez_compressed(path, **arrays)


def load(path: Path) -> dict:
    """The inverse of :func:`save`."""
    results: dict = {k: {} for k in ("seconds", "sweep_seconds", *PER_RUN, *(f"sweep_{k}" for k in PER_RUN))}
    with np.load(path) as data:
        for key in data.files:
            kind, *parts = key.split("|")
            value = data[key]
            if kind.endswith("seconds"):
                results[kind][int(parts[0])] = float(value)
                continue
            if kind.endswith("digests"):
                value = str(value)
            if kind.startswith("sweep_"):
                results[kind][int(parts[0]), parts[1], float(parts[2]), parts[3]] = value
            else:
                results[kind][int(parts[0]), parts[1], parts[2]] = value
    return results


def _ring(data: Path, *, progress: bool) -> dict:
    """:func:`ring_check`, keeping its wall time and load in ``ring_seconds.json`` when it ran anything.

    When every ring run was already stored, its time is the stored one (or None: resumed, not timed).
    """
    import json

    stored = data / "ring_seconds.json"
    done = all((data / f"ring-{rule}" / "episodes.parquet").exists() for rule in RING_RULES)
    ring = ring_check(data, progress=progress)
    if not done:
        stored.write_text(json.dumps({"seconds": round(ring["seconds"], 1), "load": ring["load"]}))
        return ring
    text = stored.read_text() if stored.exists() else ""
    kept = json.loads(text) if text.strip().startswith("{") else {"seconds": float(text)} if text.strip() else {}
    ring["seconds"], ring["load"] = kept.get("seconds"), kept.get("load")
    return ring


def report_section(out: Path, quick: bool, workers: int | None) -> str:
    """The section as ``python -m analysis`` includes it (figures into ``out/figures``, values into ``out/data/rules``).

    ``workers`` is accepted for the common signature; the study runs in this process
    (its runs are seconds each, a pool would cost more than it saves).
    """
    budget = QUICK if quick else FULL
    results = run(budget, progress=not quick)
    save(results, out / "data" / "rules" / ("quick.npz" if quick else "results.npz"))
    if not quick:
        results["ring"] = _ring(out / "data" / "rules", progress=True)
    return write_section(results, budget, out / "figures", quick)


def insert(report: Path, section: str) -> None:
    """Put ``section`` into ``report`` between the markers, or before appendix A if they are absent."""
    insert_between(report, section, START, END, before=title("benchmarks", "").rstrip())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m analysis.rules_study", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny budget; prints the section, leaves REPORT.md alone")
    parser.add_argument("--out", type=Path, default=ROOT / "analysis", help="folder of REPORT.md and figures/")
    parser.add_argument("--reuse", action="store_true", help="rewrite the section from OUT/data/rules/results.npz")
    args = parser.parse_args(argv)
    out = args.out
    if args.quick and args.out == ROOT / "analysis":
        import tempfile

        # A quick figure must not overwrite the study's committed one.
        out = Path(tempfile.mkdtemp(prefix="rules-study-quick-"))
    cached = out / "data" / "rules" / "results.npz"
    if args.reuse and not args.quick and cached.exists():
        results = load(cached)
        if (out / "data" / "rules" / "ring-q").exists():
            # Finished ring runs are reused by run_study, with the stored time of the run that made them.
            results["ring"] = _ring(out / "data" / "rules", progress=False)
        section = write_section(results, FULL, out / "figures", False)
    else:
        section = report_section(out, args.quick, None)
    if not args.quick:
        insert(args.out / "REPORT.md", section)
        print(f"rules study: inserted into {args.out / 'REPORT.md'}", file=sys.stderr)
    print(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())
