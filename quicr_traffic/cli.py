"""The ``quicr-traffic`` command.

``quicr-traffic calibrate SCENARIO`` measures a SUMO ring's lane speeds
(the calibrated road utility). ``quicr-traffic run [SCENARIO]`` runs a scenario (a file, or a built-in name;
``traffic_50`` by default) and writes a results directory; ``quicr-traffic plot
DIR`` redraws its figures from the saved tables; ``quicr-traffic export DIR`` writes its
episode table as CSV; ``quicr-traffic scenarios``
lists the built-ins. Errors the user can fix print one line and exit with 2;
Ctrl-C exits with 130 and SIGTERM with 143, keeping every finished run.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from quicr_traffic import __version__
from quicr_traffic.errors import ConfigError, QuicrError, ScenarioError


def _int_at_least(low: int, high: int | None = None):
    """An argparse type: an integer >= ``low`` (and <= ``high``), written in ASCII digits (Python's
    ``int`` would also take ``1_0`` and full-width digits)."""
    expected = f"an integer >= {low}" + (f" and <= {high:,}" if high is not None else "")

    def parse(text: str) -> int:
        digits = text.strip()
        if not (digits.isascii() and digits.lstrip("+-").isdigit()):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        value = int(digits)
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    return parse


_positive_int = _int_at_least(1)
#: ``analyze --starts`` and ``--alignment-episodes``: each is a loop over games or episodes, and a
#: million of either is already hours; beyond it a typo would just compute for ever.
MAX_ANALYZE_SAMPLES = 1_000_000
_non_negative_int = _int_at_least(0)
#: ``calibrate --neighbours``: the allocations drawn uniformly (``--uniform``) and near the first
#: fit's optimum and selfish equilibrium (``--near``) when not given.
NEIGHBOUR_UNIFORM = 150
NEIGHBOUR_NEAR = 90


def _int_list(text: str) -> tuple[int, ...]:
    parts = text.split(",")
    if any(not part.strip() for part in parts):
        raise argparse.ArgumentTypeError(f"expected integers >= 1 separated by commas, with no empty item; got {text!r}")
    return tuple(_positive_int(part) for part in parts)


def _number_list(low: float, high: float, *, low_open: bool):
    """An argparse type: numbers in [low, high] (or (low, high]) separated by commas, as ``_int_list``."""
    interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"

    def parse(text: str) -> tuple[float, ...]:
        parts = text.split(",")
        if any(not part.strip() for part in parts):
            raise argparse.ArgumentTypeError(
                f"expected numbers in {interval} separated by commas, with no empty item; got {text!r}")
        values = []
        for part in parts:
            try:
                value = float(part)
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected numbers in {interval}, got {part.strip()!r}") from None
            if not (low < value <= high if low_open else low <= value <= high):
                raise argparse.ArgumentTypeError(f"expected numbers in {interval}, got {part.strip()!r}")
            values.append(value)
        return tuple(values)

    return parse


def _episode_list(text: str) -> tuple[int, ...]:
    episodes = []
    for part in text.split(","):
        if part.strip():
            if not (part.strip().isascii() and part.strip().isdigit()):
                raise argparse.ArgumentTypeError(f"expected episode numbers >= 0 such as 0,99, got {text!r}")
            episodes.append(int(part))
    if len(set(episodes)) != len(episodes):
        raise argparse.ArgumentTypeError(f"expected distinct episode numbers, got {text!r}")
    return tuple(sorted(episodes))


def _name_list(text: str) -> tuple[str, ...]:
    parts = [part.strip() for part in text.split(",")]
    if any(not part for part in parts):
        raise argparse.ArgumentTypeError(f"expected names separated by commas, with no empty item; got {text!r}")
    return tuple(parts)


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (``quicr-traffic: error: ...``) and exit status 2."""

    def error(self, message: str):
        command = self.prog.removeprefix("quicr-traffic").strip()
        print(f"quicr-traffic: error: {command + ': ' if command else ''}{_one_line(message)} "
              f"(see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


#: The longest error message printed; a longer one (a huge value echoed back) is cut in the middle.
MESSAGE_CHARACTERS = 2000


def _one_line(message: str) -> str:
    """``message`` as one bounded line: line breaks escaped, the middle of a huge one left out."""
    line = message.replace("\r", "\\r").replace("\n", "\\n")
    if len(line) > MESSAGE_CHARACTERS:
        half = MESSAGE_CHARACTERS // 2
        line = f"{line[:half]} [... {len(line) - 2 * half} characters ...] {line[-half:]}"
    return line


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="quicr-traffic",
        description="QUICR-learning vs Q, local Q and DL on traffic congestion (abstract roads or SUMO lanes).",
    )
    parser.add_argument("--version", action="version", version=f"quicr-traffic {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a scenario and write a results directory")
    run.add_argument("scenario", nargs="?", default=None,
                     help="scenario file, or a built-in name (default: traffic_50)")
    run.add_argument("--out", type=Path, default=None, help="results directory (default: results/<scenario name>)")
    run.add_argument("--seeds", type=_positive_int, help="override [learning].seeds")
    run.add_argument("--episodes", type=_positive_int, help="override [learning].episodes")
    run.add_argument("--seed", type=_non_negative_int, help="override [learning].seed, the run seed every trial derives from")
    run.add_argument("--drivers", type=_int_list, help="override [drivers].count, e.g. 50 or 40,100,200")
    run.add_argument("--algorithms", type=_name_list, help="override [learning].algorithms, e.g. q,quicr")
    run.add_argument("--epsilon", type=_number_list(0.0, 1.0, low_open=False),
                     help="override [learning].epsilon, e.g. 0.05 or 0.01,0.05,0.2 (several values: a sweep axis)")
    run.add_argument("--alpha", type=_number_list(0.0, 1.0, low_open=True),
                     help="override [learning].alpha, e.g. 0.5 or 0.1,0.5 (several values: a sweep axis)")
    run.add_argument("--horizon", type=_int_list,
                     help="override [episode].horizon, e.g. 8 or 4,8,16 (several values: a sweep axis; "
                          "the runs are the product of every swept axis)")
    run.add_argument("--workers", type=_positive_int, help="local worker processes (default: the machine's cores)")
    run.add_argument("--scheduler", help="run on Dask: tcp://HOST:PORT of a scheduler, or 'local'")
    run.add_argument("--force", action="store_true", help="replace results of a different scenario in --out")
    run.add_argument("--yes", action="store_true",
                     help="start a study estimated to take over an hour without asking (needed when stdin is not "
                          "a terminal)")
    run.add_argument("--gui", action="store_true", default=None,
                     help="SUMO scenarios: watch in sumo-gui (over TraCI; needs a display; one run at a time)")
    run.add_argument("--no-plots", action="store_true", help="skip the figures")
    run.add_argument("--csv", action="store_true",
                     help="also write the episode table as DIR/episodes.csv (it is DIR/episodes.parquet; "
                          "quicr-traffic export DIR writes the CSV later)")
    run.add_argument("--save-q", action="store_true",
                     help="road models (abstract and SUMO): save each run's final Q-tables as DIR/runs/<run>.q.npz "
                          "(load with quicr_traffic.policy.load_policy)")
    run.add_argument("--rewards", choices=("model", "measured"), default=None,
                     help="SUMO scenarios: override [sumo].rewards: the road utility of the final lane counts "
                          "(model), or SUMO's measured objective with re-simulated counterfactuals (measured)")
    run.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                     help="import this Python module first: it registers a model of its own "
                          "(quicr_traffic.models.register); may be given more than once")
    run.add_argument("--snapshots", type=_episode_list, default=(), metavar="E[,E...]",
                     help="SUMO scenarios: picture the vehicles at each decision of these episodes (0 = first), "
                          "lane by position, in DIR/snapshots/")

    plot = sub.add_parser("plot", help="redraw the figures of a results directory from its tables")
    plot.add_argument("directory", type=Path, help="a results directory written by quicr-traffic run")
    plot.add_argument("--svg", action="store_true", help="also write SVG")

    export = sub.add_parser("export", help="write a results directory's episode table as CSV (DIR/episodes.csv)")
    export.add_argument("directory", type=Path, help="a results directory written by quicr-traffic run")

    analyze = sub.add_parser(
        "analyze", help="Tragedy-of-the-Commons analysis of a results directory (occupancy, equilibria, alignment)")
    analyze.add_argument("directory", type=Path, help="a results directory written by quicr-traffic run")
    analyze.add_argument("--starts", type=_int_at_least(1, MAX_ANALYZE_SAMPLES), default=100,
                         help="random starts of best-response dynamics per reward game (default 100)")
    analyze.add_argument("--alignment-episodes", type=_int_at_least(1, MAX_ANALYZE_SAMPLES), default=200,
                         help="episodes sampled per policy for alignment and sensitivity (default 200)")
    analyze.add_argument("--learned", action="store_true",
                         help="also measure alignment on each learner's own (retrained) policy")
    analyze.add_argument("--no-plots", action="store_true", help="skip the figures")

    cal = sub.add_parser("calibrate", help="SUMO ring scenarios: measure every lane's speed v_j(k) and fit the road utility")
    cal.add_argument("scenario", help="scenario file, or a built-in name (e.g. sumo_ring)")
    cal.add_argument("--out", type=Path, default=None, help="output folder (default: calibration/<scenario name>)")
    cal.add_argument("--seeds", type=_positive_int, default=3,
                     help="SUMO seeds per (lane, load), or with --neighbours per allocation (default: 3)")
    cal.add_argument("--drivers", type=_int_list, help="override [drivers].count, e.g. 50 or 40,100")
    cal.add_argument("--workers", type=_positive_int, default=1,
                     help="processes measuring driver counts in parallel (default 1; same outputs for any number)")
    cal.add_argument("--neighbours", action="store_true",
                     help="measure whole allocations and fit lane speeds on their neighbours' counts too "
                          "(needs [sumo] settle = true; writes neighbours.csv for [roads] utility = \"neighbours\")")
    # None when not given, so that either without --neighbours is refused rather than ignored.
    cal.add_argument("--uniform", type=_positive_int, default=None,
                     help=f"with --neighbours: allocations drawn uniformly (default {NEIGHBOUR_UNIFORM})")
    cal.add_argument("--near", type=_positive_int, default=None,
                     help="with --neighbours: allocations nearest the first fit's optimum and selfish equilibrium "
                          f"(default {NEIGHBOUR_NEAR})")

    scenarios = sub.add_parser("scenarios", help="list the built-in scenarios, or print one to copy and edit")
    scenarios.add_argument("--show", metavar="NAME",
                           help="print the built-in scenario NAME as resolved TOML, ready to save, edit and "
                                "run, after a comment naming the file it comes from")
    return parser


class _Terminated(KeyboardInterrupt):
    """SIGTERM, unwound like Ctrl-C: the workers are stopped and finished runs kept."""


def _on_sigterm(signum, frame) -> None:
    raise _Terminated


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "plot":
            return _plot(args)
        if args.command == "analyze":
            return _analyze(args)
        if args.command == "export":
            return _export(args)
        if args.command == "calibrate":
            return _calibrate(args)
        return _scenarios(args.show)
    except KeyboardInterrupt as exc:
        what = "terminated" if isinstance(exc, _Terminated) else "interrupted"
        print(f"quicr-traffic: {what}; {_what_was_kept(args.command)}", file=sys.stderr)
        return 143 if isinstance(exc, _Terminated) else 130
    except QuicrError as exc:
        print(f"quicr-traffic: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    finally:
        signal.signal(signal.SIGTERM, previous)


def _what_was_kept(command: str) -> str:
    """What an interrupted ``command`` leaves on disk, for its one line."""
    if command == "calibrate":
        # calibrate measures everything first and writes its files only at the end.
        return "nothing was written (a calibration is written when it finishes)"
    if command == "run":
        return "finished runs are saved; rerun the same command to resume"
    # plot, analyze, export: every file goes through an atomic rename.
    return "stopped; each file it writes appears whole or not at all"


def _load_scenario(arg: str | None, *, calibration: bool = True):
    from quicr_traffic.scenario import load_scenario

    return load_scenario(arg, calibration=calibration)


def _calibrate(args: argparse.Namespace) -> int:
    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.progress import Progress
    from quicr_traffic.sumo.calibrate import calibrate, episodes_needed

    if not args.neighbours:
        for flag, value in (("--uniform", args.uniform), ("--near", args.near)):
            if value is not None:
                raise ConfigError(f"{flag}: only with --neighbours (it sets how many allocations --neighbours measures)")
    s = scenario_io.with_overrides(_load_scenario(args.scenario, calibration=False), drivers=args.drivers)
    if s.sumo is None:
        raise ScenarioError(f"{args.scenario}: calibrate needs a SUMO ring scenario (model = \"sumo\")")
    if s.axes():
        raise ScenarioError(f"{args.scenario}: calibrate measures one setting; this scenario sweeps "
                            f"{', '.join(s.axes())} (give each key one value)")
    out = args.out if args.out is not None else Path("calibration") / s.name
    if args.neighbours:
        return _calibrate_neighbours(args, s, out)
    with Progress(total=episodes_needed(s, args.seeds), runs=1, label=f"calibrate {s.name}") as bar:
        result = calibrate(s, out, seeds=args.seeds, progress=bar.advance, workers=args.workers)
    for _, row in result.fit.iterrows():
        print(f"drivers {int(row['drivers']):>4}  lane {int(row['lane'])} ({row['speed_limit']:.0f} m/s): "
              f"v(1) {row['free_speed']:5.2f}  v(n) {row['full_lane_speed']:5.2f} m/s  "
              f"R² speed {row['r2_speed']:.3f}  flow {row['r2_flow']:.3f}  (Underwood R² {row['underwood_r2_speed']:.3f})")
    for path in result.files:
        print(path)
    print(f"calibrated in {result.seconds:.1f} s; use it with [roads] utility = \"calibrated\", "
          f"calibration = {_calibration_key(result.files[0], s.source)}")
    return 0


def _calibration_key(table: Path, source: Path | None) -> str:
    """``[roads] calibration``'s value for ``table`` as TOML, as the scenario file ``source`` reads it
    (relative to its folder; absolute for a built-in)."""
    from quicr_traffic.paths import as_written_in
    from quicr_traffic.scenario import toml_value

    return toml_value(as_written_in(table, source))


def _calibrate_neighbours(args: argparse.Namespace, s, out: Path) -> int:
    from quicr_traffic.progress import Progress
    from quicr_traffic.sumo.neighbours import calibrate_neighbours, episodes_needed

    if len(s.drivers.count) != 1:
        raise ScenarioError(f"--neighbours calibrates one driver count; give --drivers N (the scenario has "
                            f"{list(s.drivers.count)})")
    n = s.drivers.count[0]
    seeds = args.seeds
    uniform = NEIGHBOUR_UNIFORM if args.uniform is None else args.uniform
    near = NEIGHBOUR_NEAR if args.near is None else args.near
    with Progress(total=episodes_needed(uniform, near, seeds), runs=1,
                  label=f"calibrate --neighbours {s.name}") as bar:
        result = calibrate_neighbours(s, out, drivers=n, uniform=uniform, near=near, seeds=seeds,
                                      workers=args.workers, progress=bar.advance)
    errors = result.choice.errors
    for r in sorted({r for r, _ in errors}):
        h = min((h for rr, h in errors if rr == r), key=lambda h: errors[(r, h)])
        print(f"reach {r}: cross-validated RMSE {errors[(r, h)]:.3f} m/s (bandwidth {h:g})")
    print(f"chosen: reach {result.choice.reach}, bandwidth {result.choice.bandwidth:g} vehicles; "
          f"{len(result.samples)} measured intervals")
    for path in result.files:
        print(path)
    print(f"calibrated in {result.seconds:.1f} s; use it with [roads] utility = \"neighbours\", "
          f"calibration = {_calibration_key(result.files[0], s.source)}")
    return 0


def _import_plugins(modules: list[str]) -> None:
    import importlib

    for module in modules:
        if not module.strip() or not all(part.isidentifier() for part in module.split(".")):
            raise ScenarioError(f"--plugin: expected an importable module name such as my_models.tiny, got {module!r}")
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise ScenarioError(f"--plugin: cannot import {module!r} ({exc})") from None


def _run(args: argparse.Namespace) -> int:
    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.study import run_study

    _import_plugins(args.plugin)
    s = scenario_io.with_overrides(
        _load_scenario(args.scenario),
        seeds=args.seeds, episodes=args.episodes, drivers=args.drivers, algorithms=args.algorithms, gui=args.gui,
        seed=args.seed, epsilon=args.epsilon, alpha=args.alpha, horizon=args.horizon, rewards=args.rewards,
    )
    out = args.out if args.out is not None else Path("results") / s.name
    if args.save_q and not s.plugin.saves_q:
        raise ScenarioError("--save-q: saves policies of the road models (abstract and SUMO); "
                            f"this scenario's model is {s.model!r}")
    if args.snapshots:
        if s.sumo is None:
            raise ScenarioError('--snapshots: needs a SUMO scenario (model = "sumo")')
        if max(args.snapshots) >= s.learning.episodes:
            raise ScenarioError(f"--snapshots: episode {max(args.snapshots)} is past the last episode "
                                f"{s.learning.episodes - 1}")
    gui = s.sumo is not None and s.sumo.gui
    if gui:
        from quicr_traffic.sumo.process import check_display  # before anything is written

        check_display()
    # One sumo-gui window at a time: several workers would open several.
    workers = 1 if gui else args.workers
    if not _confirm_long_study(s, workers=workers, scheduler=args.scheduler, yes=args.yes):
        print("quicr-traffic: not started", file=sys.stderr)
        return 1
    study = run_study(s, out, workers=workers, scheduler=args.scheduler, force=args.force,
                      plots=not args.no_plots, snapshots=args.snapshots, save_q=args.save_q,
                      notice=lambda line: print(f"quicr-traffic: {line}", file=sys.stderr))
    # After the study, so that an error before it stays the only line printed.
    for line in s.plugin.notices(s):
        print(f"note: {line}", file=sys.stderr)
    if args.csv and not study.episodes.empty:
        from quicr_traffic.results import export_csv

        export_csv(out)
    print(_summary_text(study.summary))
    print(f"\nresults: {out}  ({_runs(study.computed)} computed in {study.seconds:.1f} s)")
    if study.failed:
        print(f"quicr-traffic: {_runs(study.failed)} failed twice; see {out / 'failures.csv'}", file=sys.stderr)
        return 1
    return 0


def _confirm_long_study(s, *, workers: int | None, scheduler: str | None, yes: bool) -> bool:
    """Whether to start: a study estimated past an hour is announced and needs ``--yes`` or a yes typed.

    Raises:
        ConfigError: the estimate is over the threshold, stdin is not a terminal, and no ``--yes``
            (so that a script never starts days of computing unawares); the one line says how long.
    """
    from quicr_traffic.errors import ConfigError
    from quicr_traffic.estimate import THRESHOLD, estimate_time
    from quicr_traffic.executors import default_workers
    from quicr_traffic.study import check_memory

    count = workers or default_workers()
    check_memory(s, workers=count, remote=scheduler not in (None, "local"))  # a study too large is refused first
    estimate = estimate_time(s, workers=count)
    if estimate is None or estimate.seconds <= THRESHOLD or yes:
        return True
    if not sys.stdin.isatty():
        raise ConfigError(f"this study would take {estimate.text()}; pass --yes to start it anyway, or use fewer "
                          "--seeds, --drivers or --episodes")
    print(f"quicr-traffic: this study would take {estimate.text()}", file=sys.stderr)
    try:
        answer = input("start it? [y/N] ")
    except EOFError:
        answer = ""
    return answer.strip().lower() in ("y", "yes")


def _runs(count: int) -> str:
    return f"{count} run" if count == 1 else f"{count} runs"


def _mean_sd(mean: float, sd: float, seeds: int) -> str:
    """``0.912 ± 0.013``, or ``0.912 ± n/a`` for one seed (no spread to give), 15 wide."""
    spread = "n/a" if int(seeds) < 2 else f"{sd:.3f}"
    return f"{mean:>7.3f} ± {spread:<5}"


def _to_90(row) -> str:
    """``41 (30/30)``: the median over seeds of the episodes to 90 % of G*, and the seeds that reach it;
    ``> 2000 (13/30)`` when half of them or more never do (the report's censored median)."""
    from quicr_traffic.curves import median_text

    head = median_text(float(row["episodes_to_90_median"]), int(row["episodes"]))
    return f"{head} ({int(row['reached_90'])}/{int(row['seeds'])})"


def _summary_text(summary) -> str:
    if summary.empty:
        return "no finished runs"
    from quicr_traffic.tables import axis_columns

    greedy = "greedy_final_mean" in summary.columns
    measured = "final_measured_mean" in summary and summary["final_measured_mean"].notna().any()
    axes = axis_columns(summary)
    reference = "bound" if set(summary["model"]) == {"gridworld"} else "optimum"
    # The column fits the longest name (the grid world's quicr_episode); 11 otherwise, as it always was.
    width = max(11, *(len(str(a)) for a in summary["algorithm"]))
    lines = ["final performance (mean ± σ over seeds, last 10 % of episodes"
             + ("; greedy: epsilon = 0 at the last evaluation" if greedy else "") + "); peak of the seed-mean "
             f"curve after a trailing mean, at its episode; episodes until a seed's trailing mean reaches 90 % of "
             f"the {reference} (analysis/REPORT.md's definitions):"]
    if measured:
        lines.append("on SUMO, final, peak and to 90 % are the lane model's G/G* of the lane counts; the last "
                     "column is SUMO's own score, the measured utility over its measured reference ([sumo] "
                     "normaliser), the score SUMO judges by")
    lines += [
             f"{'model':<9} {'algorithm':<{width}} {'agents' if reference == 'bound' else 'drivers':>7} " + "".join(f"{axis:>8} " for axis in axes)
             + f"{'seeds':>5}  {'final':>15}  {'peak':>6} {'at':>6}  {'to 90 % (median)':>16}"
             + (f"  {'greedy':>15}" if greedy else "")
             + ("  SUMO: measured/reference" if measured else "")]
    for _, row in summary.iterrows():
        line = (
            f"{row['model']:<9} {row['algorithm']:<{width}} {int(row['drivers']):>7} "
            + "".join(f"{row[axis]:>8g} " for axis in axes) + f"{int(row['seeds']):>5}  "
            f"{_mean_sd(row['final_performance_mean'], row['final_performance_std'], row['seeds'])}  "
            f"{row['peak_performance']:>6.3f} {int(row['peak_episode']):>6}  {_to_90(row):>16}"
            + (f"  {_mean_sd(row['greedy_final_mean'], row['greedy_final_std'], row['seeds'])}" if greedy else "")
        )
        if measured:
            line += f"  {_mean_sd(row['final_measured_mean'], row['final_measured_std'], row['seeds'])}"
        lines.append(line)
    return "\n".join(lines)


def _folder_name(directory: Path) -> str | None:
    """The scenario name a results folder records (its figures' title, as ``run`` gives them)."""
    import tomllib

    try:
        return str(tomllib.loads((directory / "config.toml").read_text(encoding="utf-8"))["name"])
    except (OSError, KeyError, ValueError, tomllib.TOMLDecodeError):
        return None


def _check_folder(command: str, directory: Path) -> None:
    """Refuse a ``directory`` that is not a folder at all, before it is read as a results folder.

    Raises:
        ConfigError: ``directory`` does not exist, or is not a folder.
    """
    if not directory.exists():
        raise ConfigError(f"{command}: {directory}: no such folder")
    if not directory.is_dir():
        raise ConfigError(f"{command}: {directory}: not a folder (expected a results directory written by "
                          "quicr-traffic run)")


def _plot(args: argparse.Namespace) -> int:
    from quicr_traffic import plots
    from quicr_traffic.results import read_results

    _check_folder("plot", args.directory)
    episodes, summary = read_results(args.directory)
    if episodes.empty:
        raise ScenarioError(f"{args.directory}: episodes.parquet holds no runs")
    title = _folder_name(args.directory)
    for path in plots.standard_figures(episodes, summary, args.directory, title=title, svg=args.svg):
        print(path)
    for path in plots.snapshot_figures(args.directory, svg=args.svg):
        print(path)
    return 0


def _export(args: argparse.Namespace) -> int:
    from quicr_traffic.results import export_csv

    _check_folder("export", args.directory)
    print(export_csv(args.directory))
    return 0


def _analyze(args: argparse.Namespace) -> int:
    from quicr_traffic.analyze import analyze, report_text

    _check_folder("analyze", args.directory)
    result = analyze(args.directory, starts=args.starts, alignment_episodes=args.alignment_episodes,
                     learned_policies=args.learned, plots=not args.no_plots)
    print(report_text(result))
    return 0


def _scenarios(show: str | None = None) -> int:
    from quicr_traffic import scenario as scenario_io

    paths = scenario_io.builtin_paths()
    if show is not None:
        (path,) = [p for p in paths if p.stem == show] or [None]
        if path is None:
            raise ScenarioError(f"--show: no built-in scenario {show!r}; the built-ins are: "
                                + ", ".join(p.stem for p in paths))
        # The resolved scenario: shipped networks and tables as package:NAME, so the copy
        # runs from any folder (the file's own relative paths would not).
        print(f"# {scenario_io.description(path)}\n# the built-in {show!r}, from {path}")
        print(scenario_io.to_toml(scenario_io.load(path)), end="")
        return 0
    rows = []
    for path in paths:
        s = scenario_io.load(path)
        counts = ",".join(str(n) for n in s.drivers.count)
        kind = f"{s.grid.distribution} grid" if s.grid is not None else s.episode.kind
        rows.append((path.stem, s.model, kind, counts, scenario_io.description(path)))
    header = ("name", "model", "kind", "drivers", "description")
    widths = [max(len(row[i]) for row in (header, *rows)) for i in range(4)]
    for row in (header, *rows):
        print("  ".join(f"{cell:<{w}}" for cell, w in zip(row[:4], widths)) + "  " + row[4])
    return 0


if __name__ == "__main__":
    sys.exit(main())
