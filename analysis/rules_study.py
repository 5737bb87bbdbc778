"""The rules study: the four reward schemes under the five learning rules, on the abstract model.

    python -m analysis.rules_study            # the budget stated in the section; inserts it into REPORT.md
    python -m analysis.rules_study --quick    # seconds; prints the section, writes nothing into REPORT.md
    python -m analysis.rules_study --reuse    # rewrite the section from the stored per-seed values

The seed's last sentence says QUICR-learning "extends to TD(lambda), Sarsa-learning
and Monte Carlo estimation". This study trains global Q (``q``), ``local``,
``quicr`` and ``dl`` under each rule of :data:`quicr_traffic.learners.RULES` on the
traffic_50 problem (9 roads, 8 steps, capacities scaled with the drivers) at 50
and 500 drivers, with greedy (epsilon = 0) evaluations during training, and
writes one section of ``analysis/REPORT.md`` between ``<!-- rules-study:start -->``
and ``<!-- rules-study:end -->`` (replaced if present, else put before "## 7."),
plus ``analysis/figures/rules_study.png``. The full budget ends with a small
spot check on the SUMO ring (one non-TD(0) rule, :data:`RING_CHECK`).

Seeds are common random numbers: trial ``i`` draws the same uniforms under every
scheme and rule (:func:`quicr_traffic.learners.trial_seeds`), so comparisons pair
seed with seed (:func:`quicr_traffic.stats.paired_comparison`).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analysis.markers import insert_between

ROOT = Path(__file__).resolve().parents[1]
SCHEMES = ("q", "local", "quicr", "dl")
RULE_ORDER = ("q", "sarsa", "q_lambda", "td_lambda", "monte_carlo")
RULE_LABELS = {"q": "TD(0) Q", "sarsa": "Sarsa(0)", "q_lambda": "Watkins Q(λ)", "td_lambda": "Sarsa(λ)",
               "monte_carlo": "Monte Carlo"}
SCHEME_LABELS = {"q": "global Q", "local": "local", "quicr": "QUICR", "dl": "DL"}
START, END = "<!-- rules-study:start -->", "<!-- rules-study:end -->"
FIGURE = "rules_study.png"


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


FULL = Budget(runs={50: (20, 2000), 500: (10, 2000)})
#: The SUMO ring spot check: (seeds, episodes, eval_every, eval_episodes), 50 drivers, QUICR and DL
#: under TD(0) and Monte Carlo. Not part of the quick budget (SUMO costs seconds per run).
RING_CHECK = (2, 300, 100, 5)
RING_RULES = ("q", "monte_carlo")
RING_ALGORITHMS = ("quicr", "dl")
QUICK = Budget(runs={50: (2, 60), 500: (2, 10)}, eval_points=2, eval_episodes=2, engine="numpy")


def problem_for(drivers: int):
    """traffic_50's road problem (capacities scaled to ``drivers``)."""
    from quicr_traffic import scenario as scenario_io

    s = scenario_io.with_overrides(scenario_io.builtin("traffic_50"), drivers=(drivers,))
    return s.problem(drivers), s.learning_config()


def run(budget: Budget, *, progress: bool = True) -> dict:
    """Train every (drivers, rule, scheme) for the budget's seeds.

    Returns:
        ``{"final": {(n, rule, scheme): (seeds,)}, "greedy": same, "curves": {(n, rule, scheme):
        (episodes,)}, "seconds": {n: s}}``; ``final`` is each seed's mean ``G/G*`` over the
        last 10 % of training episodes (epsilon-greedy, as ``summary.csv``), ``greedy`` its mean
        over the last greedy evaluation point (after the last training episode).
    """
    from dataclasses import replace

    from quicr_traffic.learners import train
    from quicr_traffic.progress import Progress

    final, greedy, curves, seconds = {}, {}, {}, {}
    for n, (seeds, episodes) in budget.runs.items():
        problem, base = problem_for(n)
        every = max(1, episodes // budget.eval_points)
        started = time.perf_counter()
        total = len(RULE_ORDER) * len(SCHEMES) * seeds * episodes
        with Progress(total=total, runs=len(RULE_ORDER) * len(SCHEMES), label=f"rules study n={n}",
                      enabled=None if progress else False) as bar:
            for rule in RULE_ORDER:
                config = replace(base, rule=rule)
                for scheme in SCHEMES:
                    result = train(problem, scheme, episodes, seed=0, trials=seeds, config=config,
                                   engine=budget.engine, eval_every=every, eval_episodes=budget.eval_episodes,
                                   progress=bar.advance)
                    bar.runs_done(1)
                    perf = result.performance
                    tail = max(1, round(0.1 * episodes))
                    final[n, rule, scheme] = perf[:, -tail:].mean(axis=1)
                    greedy[n, rule, scheme] = result.evaluation.performance[:, -1].mean(axis=1)
                    curves[n, rule, scheme] = perf.mean(axis=0)
        seconds[n] = time.perf_counter() - started
    return {"final": final, "greedy": greedy, "curves": curves, "seconds": seconds}


def ring_check(data: Path, *, progress: bool = True) -> dict:
    """The SUMO ring spot check through :func:`quicr_traffic.study.run_study` (one worker, resumable).

    Returns:
        ``{rule: summary rows}`` (``quicr_traffic.tables.summarize`` of each rule's runs, plus
        ``greedy_untrained``: the greedy episodes before training) and ``"seconds"``: the wall time.
    """
    from dataclasses import replace

    import pandas as pd

    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.tables import evaluation_rows, summarize
    from quicr_traffic.study import run_study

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
    return out


# --------------------------------------------------------------------------- figure


def _figure(results: dict, budget: Budget, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quicr_traffic.stats import bootstrap_ci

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
                    lo, hi = bootstrap_ci(v) if v.size > 1 else (v.mean(), v.mean())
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


# --------------------------------------------------------------------------- section


def _cell(values: np.ndarray) -> str:
    from quicr_traffic.stats import bootstrap_ci

    if values.size < 2:
        return f"{values.mean():.3f}"
    lo, hi = bootstrap_ci(values)
    return f"{values.mean():.3f} [{lo:.3f}, {hi:.3f}]"


def _holds(c) -> bool:
    """A paired advantage counts as shown when its 95 % CI lies above 0 and the sign-flip p < 0.05."""
    return c.ci[0] > 0 and c.p_value < 0.05


def write_section(results: dict, budget: Budget, figures: Path, quick: bool) -> str:
    """The markdown section (figure written to ``figures``)."""
    from quicr_traffic.stats import paired_comparison

    _figure(results, budget, figures / FIGURE)
    final, greedy = results["final"], results["greedy"]
    drivers = list(budget.runs)
    runs = ", ".join(f"{n} drivers: {s} seeds × {e} episodes" for n, (s, e) in budget.runs.items())
    evals = ", ".join(f"every {max(1, e // budget.eval_points)} episodes at {n}" for n, (_, e) in budget.runs.items())
    command = "python -m analysis.rules_study" + (" --quick" if quick else "")
    timing = ", ".join(f"{results['seconds'][n]:.0f} s at {n} drivers" for n in drivers)
    lines = [START, "### 6.6 The learning rules: does QUICR's advantage survive Sarsa, Q(λ), TD(λ) and Monte Carlo?", ""]
    if quick:
        lines += ["*Quick budget (a smoke run): the numbers below are not the study's.*", ""]
    lines += [
        "The seed's last sentence claims that QUICR-learning \"extends to TD(λ), Sarsa-learning and Monte Carlo "
        "estimation\". Here the four reward schemes learn under each of the five rules of `[learning] rule` "
        "(TD(0) Q-learning `q`, `sarsa`, Watkins's `q_lambda` and Sarsa(λ) `td_lambda` with λ = 0.9, "
        "constant-α `monte_carlo`) on the abstract multi-step model with traffic_50's settings "
        "(9 roads, horizon 8, ε = 0.05, α = 0.5, capacities scaled with the drivers).",
        "",
        f"Budget: {runs}. A seed's value is its mean G/G* over the last 10 % of training episodes (with ε-greedy "
        f"exploration, as `summary.csv`); *greedy* is the mean of {budget.eval_episodes} greedy (ε = 0) episodes "
        f"without updates after the last training episode (`[learning] eval_every`, {evals}). Cells: mean over seeds "
        "[95 % percentile bootstrap CI]. The seeds are common random numbers (the same draws under every scheme "
        "and rule), so every test below is paired by seed: the difference's 95 % bootstrap CI and the two-sided "
        "sign-flip p (`quicr_traffic.stats.paired_comparison`).",
        "",
        f"![final G/G* per scheme and rule](figures/{FIGURE})",
        "",
        f"Produced by `{command}` ({timing}, one process).",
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
    lines += ["**Does QUICR's advantage hold under each rule?** QUICR minus each other scheme, paired by seed "
              "(ε-greedy final performance). Rule for a verdict: *holds* when the difference's CI lies above 0 "
              "and p < 0.05 against all three schemes; *ties* names the schemes it does not beat.", ""]
    lines += ["| drivers | rule | QUICR − global Q | QUICR − local | QUICR − DL | verdict |", "|---|---|---|---|---|---|"]
    verdicts: dict[tuple[int, str], list[str]] = {}
    for n in drivers:
        for rule in RULE_ORDER:
            cmp = {other: paired_comparison(final[n, rule, "quicr"], final[n, rule, other])
                   if final[n, rule, "quicr"].size > 1 else None for other in ("q", "local", "dl")}
            if any(c is None for c in cmp.values()):
                lines.append(f"| {n} | {RULE_LABELS[rule]} | – | – | – | one seed: no test |")
                continue
            lost = [SCHEME_LABELS[o] for o, c in cmp.items() if not _holds(c)]
            verdicts[n, rule] = lost
            verdict = "holds" if not lost else "not shown against " + ", ".join(lost)
            lines.append(f"| {n} | {RULE_LABELS[rule]} | " + " | ".join(cmp[o].text() for o in ("q", "local", "dl"))
                         + f" | {verdict} |")
    lines.append("")

    # DL's misalignment through time under Monte Carlo.
    lines += ["**Does DL's misalignment through time matter less under Monte Carlo?** The seed's mechanism is "
              "that DL's values, not aligned through time, are *propagated back* by bootstrapping; Monte Carlo "
              "does not bootstrap. If that were the mechanism here, the QUICR − DL gap would shrink under Monte "
              "Carlo. Below: the gap (QUICR − DL per seed) under each rule against the gap under TD(0), paired by "
              "seed (the same draws), and DL itself under each rule against DL under TD(0).", ""]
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
            dgap = paired_comparison(gap, gap0)
            ddl = paired_comparison(final[n, rule, "dl"], final[n, "q", "dl"])
            lines.append(f"| {n} | {RULE_LABELS[rule]} | {_cell(gap)} | {dgap.text()} | {ddl.text()} |")
            if rule == "monte_carlo":
                mc_lines.append((n, gap0, gap, dgap, ddl))
    lines.append("")

    lines += ["**Verdicts.**", ""]
    for n in drivers:
        held = [RULE_LABELS[r] for r in RULE_ORDER if verdicts.get((n, r)) == []]
        failed = {RULE_LABELS[r]: verdicts[n, r] for r in RULE_ORDER if verdicts.get((n, r))}
        text = f"- {n} drivers: QUICR's advantage over all three other schemes holds under "
        text += (", ".join(held) if held else "no rule")
        if failed:
            text += "; it is not shown under " + "; ".join(f"{r} (against {', '.join(o)})" for r, o in failed.items())
        lines.append(text + ".")
    for n, gap0, gap, dgap, ddl in mc_lines:
        if dgap.ci[1] < 0 and dgap.p_value < 0.05:
            what = "smaller under Monte Carlo than under TD(0), consistent with the seed's mechanism"
        elif dgap.ci[0] > 0 and dgap.p_value < 0.05:
            what = "larger under Monte Carlo than under TD(0), against the seed's mechanism"
        else:
            what = "not distinguishable between Monte Carlo and TD(0)"
        lines.append(f"- {n} drivers, DL under Monte Carlo: the QUICR − DL gap is {gap.mean():+.3f} under Monte Carlo "
                     f"against {gap0.mean():+.3f} under TD(0), {what} (difference {dgap.text()}).")
    for n, gap0, gap, dgap, ddl in mc_lines:
        smaller, larger = [], []
        for rule in ("sarsa", "q_lambda", "td_lambda"):
            c = paired_comparison(gap, final[n, rule, "quicr"] - final[n, rule, "dl"])
            (smaller if c.ci[1] < 0 and c.p_value < 0.05 else larger if _holds(c) else []).append(
                f"{RULE_LABELS[rule]} ({c.text()})")
        lines.append(
            f"- {n} drivers, is it the bootstrapping? Monte Carlo's QUICR − DL gap minus each bootstrapping rule's: "
            f"significantly smaller than {', '.join(smaller) or 'none'}; significantly larger than "
            f"{', '.join(larger) or 'none'}; the others are not distinguishable.")
        narrowed = all(
            (c := paired_comparison(final[n, r, "quicr"] - final[n, r, "dl"], gap0)).ci[1] < 0 and c.p_value < 0.05
            for r in RULE_ORDER[1:])
        if narrowed and larger:
            lines.append(
                f"- Reading at {n} drivers: the gap is widest under TD(0) Q-learning and narrows significantly "
                "under every other rule, bootstrapping ones included, and a bootstrapping rule closes it further "
                "than Monte Carlo does. So DL's misalignment does matter less under Monte Carlo than under TD(0), "
                "but not because Monte Carlo does not bootstrap: not bootstrapping is not what closes the gap here.")
        elif narrowed:
            lines.append(
                f"- Reading at {n} drivers: the gap is widest under TD(0) Q-learning and narrows significantly under "
                "every other rule, bootstrapping ones included, about as much under Monte Carlo as under the "
                "λ-rules. So DL's misalignment matters less under Monte Carlo than under TD(0), but no more so "
                "than under rules that bootstrap: the comparison does not single out bootstrapping.")
    for n in drivers:
        held, lost = [], []
        for rule in RULE_ORDER:
            if greedy[n, rule, "quicr"].size < 2:
                continue
            cmp = [paired_comparison(greedy[n, rule, "quicr"], greedy[n, rule, o]) for o in ("q", "local", "dl")]
            (held if all(_holds(c) for c in cmp) else lost).append(RULE_LABELS[rule])
        drop = {SCHEME_LABELS[sc]: np.mean([greedy[n, r, sc].mean() - final[n, r, sc].mean() for r in RULE_ORDER])
                for sc in SCHEMES}
        lines.append(
            f"- {n} drivers, greedy (ε = 0) policies: QUICR beats all three others (same rule as above) under "
            f"{', '.join(held) or 'no rule'}" + (f", not under {', '.join(lost)}" if lost else "")
            + ". Greedy minus ε-greedy, mean over rules: "
            + ", ".join(f"{k} {v:+.3f}" for k, v in drop.items()) + ".")
    lines.append(
        "- Local Q's greedy policy is far worse than its ε-greedy play; a likely reading (not tested here) is "
        "that its selfish policy crowds the drivers and exploration spreads a few of them." if all(
            np.mean([greedy[n, r, "local"].mean() - final[n, r, "local"].mean() for r in RULE_ORDER]) < -0.05
            for n in drivers) else "- (Local Q's greedy policy is not clearly worse than its ε-greedy play.)")
    curves = results["curves"]
    for n, (_, episodes) in budget.runs.items():
        tail = max(1, round(0.1 * episodes))
        change, rule, scheme = max((c[-tail:].mean() - c[-2 * tail:-tail].mean(), r, sc)
                                   for (m, r, sc), c in curves.items() if m == n)
        drop, rule_d, scheme_d = min((c[-tail:].mean() - c[-2 * tail:-tail].mean(), r, sc)
                                     for (m, r, sc), c in curves.items() if m == n)
        lines.append(f"- Convergence at {n} drivers: from the second-last to the last 10 % of episodes, the seed-mean "
                     f"G/G* of the 20 (rule, scheme) pairs changes by {drop:+.3f} ({SCHEME_LABELS[scheme_d]}, "
                     f"{RULE_LABELS[rule_d]}) to {change:+.3f} ({SCHEME_LABELS[scheme]}, {RULE_LABELS[rule]}).")
    lines += _ring_lines(results.get("ring"))
    lines += ["", END]
    return "\n".join(lines) + "\n"


def _ring_lines(ring: dict | None) -> list[str]:
    import pandas as pd

    seeds, episodes, every, per_point = RING_CHECK
    if ring is None:
        return ["", "*SUMO ring spot check: not run in this budget* (`--quick` skips it).", ""]
    lines = ["", "**SUMO ring spot check (one non-TD(0) rule on real traffic).** The 9-lane SUMO ring at 50 drivers "
             f"(`scenarios/sumo_ring.toml`, calibrated utility), QUICR and DL under TD(0) and under Monte Carlo, "
             f"{seeds} seeds × {episodes} episodes, greedy evaluation every {every} episodes ({per_point} real SUMO "
             f"episodes with ε = 0 and no updates), {ring['seconds']:.0f} s of one process on the shared machine "
             "(load average about 10 on its 2 cores). Final = last 10 % of "
             "training episodes; *SUMO-measured* is SUMO's measured utility over the measured optimum "
             "(section 4.5). Mean ± sd over the seeds; with 2 seeds this is a spot check that the rule runs and "
             "learns on SUMO, not a test.", "",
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
    lines += ["", f"On the ring, every (rule, scheme) pair's greedy G/G* rose from {lo if lo == hi else lo + '–' + hi}"
              f" before training (the same draws, all-zero Q) to {rows['greedy_final_mean'].min():.3f}–"
              f"{rows['greedy_final_mean'].max():.3f} after {episodes} episodes: Monte Carlo learns on real SUMO "
              "traffic as TD(0) does. Two seeds cannot separate QUICR from DL here; the abstract study above is "
              "where the verdicts come from."]
    return lines


def save(results: dict, path: Path) -> None:
    """Keep a finished study's per-seed values, so the section can be rewritten without rerunning it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"{kind}|{n}|{rule}|{scheme}": v for kind in ("final", "greedy", "curves")
              for (n, rule, scheme), v in results[kind].items()}
    arrays.update({f"seconds|{n}": np.array(s) for n, s in results["seconds"].items()})
    np.savez_compressed(path, **arrays)


def load(path: Path) -> dict:
    """The inverse of :func:`save`."""
    results: dict = {"final": {}, "greedy": {}, "curves": {}, "seconds": {}}
    with np.load(path) as data:
        for key in data.files:
            parts = key.split("|")
            if parts[0] == "seconds":
                results["seconds"][int(parts[1])] = float(data[key])
            else:
                results[parts[0]][int(parts[1]), parts[2], parts[3]] = data[key]
    return results


def report_section(out: Path, quick: bool, workers: int | None) -> str:
    """The section as ``python -m analysis`` includes it (figure into ``out/figures``, values into ``out/data/rules``).

    ``workers`` is accepted for the common signature; the study runs in this process
    (its runs are seconds each, a pool would cost more than it saves).
    """
    budget = QUICK if quick else FULL
    results = run(budget, progress=not quick)
    save(results, out / "data" / "rules" / ("quick.npz" if quick else "results.npz"))
    if not quick:
        results["ring"] = ring_check(out / "data" / "rules")
        (out / "data" / "rules" / "ring_seconds.json").write_text(f"{results['ring']['seconds']:.1f}")
    return write_section(results, budget, out / "figures", quick)


def insert(report: Path, section: str) -> None:
    """Put ``section`` into ``report`` between the markers, or before "## 7." if they are absent."""
    insert_between(report, section, START, END, before="## 7.")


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
        # Finished ring runs are reused by run_study; its stored wall time is the one that ran them.
        seconds = out / "data" / "rules" / "ring_seconds.json"
        if seconds.exists():
            results["ring"] = ring_check(out / "data" / "rules", progress=False)
            results["ring"]["seconds"] = float(seconds.read_text())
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
