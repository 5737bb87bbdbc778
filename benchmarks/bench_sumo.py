"""Wall time per decision step of the SUMO backend against raw libsumo.

Scenario: ``highway9``, episodes of ``T = 8`` decision steps, decision interval
10 s, step length 1 s (10 ``simulationStep`` calls per decision), with 50 and
500 agent vehicles. Configurations:

* ``raw``: plain libsumo, the same load and insertions (same positions, lanes,
  lane change mode) and the same number of ``simulationStep`` calls; no lane
  commands, no reads.
* ``raw+lc``: ``raw`` plus the same kind of random ``changeLane`` commands (sent
  against the lanes the commands intended, with no reads). It separates the
  work SUMO itself does for lane changes from the backend's own cost.
* ``backend``: :class:`~quicr_traffic.sumo.SumoHighway` on libsumo, random
  targets ``clip(lane + U{-1,0,1}, 0, 8)`` from a numpy Generator, lanes read back.
* ``learning``: the whole learning loop of ``quicr_traffic.sumo.training``
  (QUICR learners, reward layer, TD updates) on ``backend``.
* ``traci`` / ``traci+learning``: ``backend`` / ``learning`` with ``use_traci=True``
  (headless ``sumo`` over TraCI).

libsumo holds one simulation per process, so each worker runs in its own
subprocess (this script calling itself with ``--worker``); inside the libsumo
worker ``raw``, ``raw+lc`` and ``backend`` alternate repetition by repetition,
each opening and closing its own simulation, so they are measured side by side.
The time per decision step is the median over one repetition's decision steps
(robust to the odd scheduler hiccup on a shared machine); the table shows the
median over repetitions.

Usage, from the repository root (or anywhere once the package is installed)::

    python -m benchmarks.bench_sumo [--reps 9] [--episodes 4] [--drivers 50 500]
    python -m benchmarks.bench_sumo --ring [--drivers 50 500]

``--ring`` runs the congestible ring instead (``networks/ring9_n{N}``, standing
starts, looping routes): ``raw`` / ``raw+lc`` as above on the ring, and
``learning``, the ring's whole learning loop (QUICR on the calibrated table,
:class:`~quicr_traffic.sumo.ring.SumoRing`, the final interval's lane flows
sampled after every simulation step, the episode's traffic measures read). The
three alternate in one worker, and their order flips every repetition (raw
first, then learning first), so a drift of the machine within a repetition
does not favour one side; overheads are medians of per-repetition ratios.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NETWORK = ROOT / "networks" / "highway9.net.xml"
ROADS = 9
T = 8
DECISION_INTERVAL = 10.0
STEP_LENGTH = 1.0
LANE_CHANGE_DURATION = 5.0


def _start_layout(drivers: int, episode_seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Start lanes and positions used by every configuration for one episode."""
    from quicr_traffic.sumo import layout

    lanes = np.random.default_rng([episode_seed, 1]).integers(0, ROADS, drivers)
    # Same draw as SumoHighway.reset (rng = default_rng(episode_seed), no background).
    pos = layout.start_positions(lanes, np.random.default_rng(episode_seed), 1000.0)
    return lanes, pos


def _raw_args() -> list[str]:
    return [
        "--net-file", str(NETWORK), "--step-length", repr(STEP_LENGTH), "--begin", "0",
        "--no-step-log", "true", "--no-warnings", "true",
    ]


def _timed_decisions(libsumo, ids: list[str], lanes: np.ndarray, seed: int, steps: int,
                     lane_commands: bool) -> list[float]:
    """Wall time (s) of each of an episode's T decisions of raw stepping, with random lane commands if asked."""
    rng = np.random.default_rng(seed + 10_000)
    intended = lanes.copy()
    times = []
    for _ in range(T):
        t = time.perf_counter()
        if lane_commands:
            target = np.clip(intended + rng.integers(-1, 2, len(ids)), 0, ROADS - 1)
            for i in np.flatnonzero(target != intended).tolist():
                libsumo.vehicle.changeLane(ids[i], int(target[i]), LANE_CHANGE_DURATION)
            intended = target
        for _ in range(steps):
            libsumo.simulationStep()
        times.append(time.perf_counter() - t)
    return times


def run_raw(drivers: int, episodes: int, seed0: int, lane_commands: bool) -> dict[str, Any]:
    """Plain libsumo episodes; returns per-step and per-reset wall times (s)."""
    import libsumo

    args = _raw_args()
    libsumo.start(["sumo", *args, "--seed", "1"])
    ids = [f"agent{i}" for i in range(drivers)]
    steps = round(DECISION_INTERVAL / STEP_LENGTH)
    step_times, reset_times = [], []
    try:
        for ep in range(episodes):
            seed = seed0 + ep
            lanes, pos = _start_layout(drivers, seed)
            t = time.perf_counter()
            libsumo.load(args + ["--seed", str(seed)])
            libsumo.route.add("quicr_route", ["highway"])
            for k in np.argsort(-pos, kind="stable"):
                libsumo.vehicle.add(
                    ids[k], "quicr_route", departLane=str(int(lanes[k])),
                    departPos=f"{pos[k]:.2f}", departSpeed="max",
                )
                libsumo.vehicle.setLaneChangeMode(ids[k], 512)
            libsumo.simulationStep()
            reset_times.append(time.perf_counter() - t)
            step_times += _timed_decisions(libsumo, ids, lanes, seed, steps, lane_commands)
    finally:
        libsumo.close()
    return {"step": float(np.median(step_times)), "reset": float(np.median(reset_times))}


def run_backend(drivers: int, episodes: int, seed0: int, use_traci: bool) -> dict[str, Any]:
    """SumoHighway episodes with random targets; returns times (s) and change counts."""
    from quicr_traffic.sumo import SumoConfig, SumoHighway

    cfg = SumoConfig(
        network=NETWORK, decision_interval=DECISION_INTERVAL,
        lane_change_duration=LANE_CHANGE_DURATION, step_length=STEP_LENGTH,
    )
    step_times, reset_times = [], []
    requested = completed = collisions = teleports = 0
    with SumoHighway(cfg, roads=ROADS, drivers=drivers, seed=1, use_traci=use_traci) as hw:
        for ep in range(episodes):
            seed = seed0 + ep
            start, _ = _start_layout(drivers, seed)
            t = time.perf_counter()
            lanes = hw.reset(start, episode_seed=seed)
            reset_times.append(time.perf_counter() - t)
            rng = np.random.default_rng(seed + 10_000)
            for _ in range(T):
                t = time.perf_counter()
                target = np.clip(lanes + rng.integers(-1, 2, drivers), 0, ROADS - 1)
                r = hw.step(target)
                lanes = r.lanes
                step_times.append(time.perf_counter() - t)
                requested += r.requested
                completed += r.completed
            m = hw.episode_measures()
            collisions += int(m["collisions"])
            teleports += int(m["teleports"])
    return {
        "step": float(np.median(step_times)), "reset": float(np.median(reset_times)),
        "requested": requested, "completed": completed,
        "collisions": collisions, "teleports": teleports,
    }


def run_learning(drivers: int, episodes: int, seed0: int, use_traci: bool) -> dict[str, Any]:
    """The full learning loop of ``quicr_traffic.sumo.training`` (QUICR learners, reward layer,
    TD updates) on SumoHighway; returns per-decision and per-reset wall times (s).

    A decision step's time is the episode's wall time without its reset, over ``T``:
    action choice, lane requests, simulation, lane reads, and the episode's share of
    the reward and TD-update work.
    """
    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.learners import trial_keys
    from quicr_traffic.rewards import reward_tables
    from quicr_traffic.sumo import SumoConfig, SumoHighway

    s = scenario_io.with_overrides(scenario_io.builtin("sumo_highway"), drivers=(drivers,))
    problem = s.problem(drivers)
    tables = reward_tables(drivers, *problem.roads.arrays())
    q = np.zeros((drivers, T, problem.states, problem.actions))
    (stream_key,) = trial_keys(seed0, [0])
    cfg = SumoConfig(
        network=NETWORK, decision_interval=DECISION_INTERVAL,
        lane_change_duration=LANE_CHANGE_DURATION, step_length=STEP_LENGTH,
    )
    with SumoHighway(cfg, roads=ROADS, drivers=drivers, seed=1, use_traci=use_traci) as hw:
        return _timed_learning(hw, problem, tables, q, stream_key, episodes, seed0,
                               move=lambda step, requested: hw.step(requested).lanes)


# --------------------------------------------------------------------------- the ring


def _ring_network(drivers: int) -> Path:
    return ROOT / "networks" / f"ring9_n{drivers}.net.xml"


def run_ring_raw(drivers: int, episodes: int, seed0: int, lane_commands: bool) -> dict[str, Any]:
    """Plain libsumo on the ring: the same looping routes, placements (standing starts) and steps."""
    import libsumo

    from quicr_traffic.sumo.ring import read_ring, ring_departures, ring_positions

    info = read_ring(_ring_network(drivers))
    args = [a if a != str(NETWORK) else str(_ring_network(drivers)) for a in _raw_args()]
    libsumo.start(["sumo", *args, "--seed", "1"])
    ids = [f"agent{i}" for i in range(drivers)]
    steps = round(DECISION_INTERVAL / STEP_LENGTH)
    laps = 400
    step_times, reset_times = [], []
    try:
        for ep in range(episodes):
            seed = seed0 + ep
            lanes, _ = _start_layout(drivers, seed)
            pos = ring_positions(lanes, np.random.default_rng(seed), info.usable)
            departures = ring_departures(pos, info.edge_lengths)
            t = time.perf_counter()
            libsumo.load(args + ["--seed", str(seed)])
            libsumo.route.add("loop_ab", ["ab", "ba"] * laps)
            libsumo.route.add("loop_ba", ["ba", "ab"] * laps)
            for k in np.argsort(-pos, kind="stable").tolist():
                edge, front = departures[k]
                libsumo.vehicle.add(ids[k], f"loop_{edge}", departLane=str(int(lanes[k])),
                                    departPos=f"{front:.2f}", departSpeed="0")
                libsumo.vehicle.setLaneChangeMode(ids[k], 512)
            libsumo.simulationStep()
            reset_times.append(time.perf_counter() - t)
            step_times += _timed_decisions(libsumo, ids, lanes, seed, steps, lane_commands)
    finally:
        libsumo.close()
    return {"step": float(np.median(step_times)), "reset": float(np.median(reset_times))}


def _timed_learning(backend, problem, tables, q, stream_key, episodes: int, seed0: int, *, move,
                    after=None) -> dict[str, Any]:
    """QUICR learning episodes on an open SUMO backend; median per-decision and per-reset times (s).

    ``move`` is the step hook of ``play_episode``; ``after`` runs inside each episode's timing
    (the ring's measured utility).
    """
    from quicr_traffic.learners import LearningConfig, play_episode
    from quicr_traffic.rewards import SCHEME_CODES
    from quicr_traffic.streams import episode_draws

    drivers = problem.drivers
    step_times, reset_times = [], []
    for ep in range(episodes):
        seed = seed0 + ep
        reset_time = []

        def start(lanes, seed=seed, reset_time=reset_time):
            t = time.perf_counter()
            actual = backend.reset(lanes, episode_seed=seed)
            reset_time.append(time.perf_counter() - t)
            return actual

        (u,) = episode_draws(stream_key, ep, 1, drivers, T + 1)  # the training loop's stream
        t = time.perf_counter()
        play_episode(q, u, problem, LearningConfig(), SCHEME_CODES["quicr"], tables, start=start, move=move)
        if after is not None:
            after()
        episode = time.perf_counter() - t
        reset_times.append(reset_time[0])
        step_times.append((episode - reset_time[0]) / T)
    return {"step": float(np.median(step_times)), "reset": float(np.median(reset_times))}


def run_ring_learning(drivers: int, episodes: int, seed0: int) -> dict[str, Any]:
    """The ring's learning loop as ``quicr_traffic.sumo.training`` runs it: QUICR on the
    calibrated table, SumoRing lanes, the final interval measured (SUMO's flow)."""
    from quicr_traffic import scenario as scenario_io
    from quicr_traffic.learners import trial_keys
    from quicr_traffic.rewards import measured_utility
    from quicr_traffic.sumo.ring import SumoRing

    base = scenario_io.builtin("sumo_ring" if drivers == 50 else "sumo_ring_scaling")
    s = scenario_io.with_overrides(base, drivers=(drivers,))
    problem = s.problem(drivers)
    tables = problem.roads.tables(drivers)
    weight = np.asarray(problem.roads.weight)
    q = np.zeros((drivers, T, problem.states, problem.actions))
    (stream_key,) = trial_keys(seed0, [0])
    def after() -> None:
        # The per-episode reads of the training loop: traffic measures and SUMO's utility.
        ring.episode_measures()
        measured_utility(ring.last_flow, weight)

    with SumoRing(s.sumo.config(drivers), roads=ROADS, drivers=drivers, seed=1) as ring:
        return _timed_learning(ring, problem, tables, q, stream_key, episodes, seed0,
                               move=lambda step, requested: ring.step(requested, measure=step == T - 1).lanes,
                               after=after)


def worker(kind: str, drivers: int, reps: int, episodes: int) -> dict[str, list[dict[str, Any]]]:
    """Run one worker's repetitions; ``kind`` is ``libsumo`` or ``traci``."""
    out: dict[str, list[dict[str, Any]]] = {}
    # One warm-up repetition of each configuration, not recorded.
    for rep in range(reps + 1):
        seed0 = 1000 * rep
        if kind == "ring":
            jobs = {
                "raw": lambda: run_ring_raw(drivers, episodes, seed0, lane_commands=False),
                "raw+lc": lambda: run_ring_raw(drivers, episodes, seed0, lane_commands=True),
                "learning": lambda: run_ring_learning(drivers, episodes, seed0),
            }
            # The order flips every repetition (raw first, then learning first), so a drift of
            # the machine's speed within a repetition does not always favour one side.
            order = list(jobs) if rep % 2 else list(jobs)[::-1]
            results = {name: jobs[name]() for name in order}
        elif kind == "libsumo":
            results = {
                "raw": run_raw(drivers, episodes, seed0, lane_commands=False),
                "raw+lc": run_raw(drivers, episodes, seed0, lane_commands=True),
                "backend": run_backend(drivers, episodes, seed0, use_traci=False),
                "learning": run_learning(drivers, episodes, seed0, use_traci=False),
            }
        else:
            results = {
                "traci": run_backend(drivers, episodes, seed0, use_traci=True),
                "traci+learning": run_learning(drivers, episodes, seed0, use_traci=True),
            }
        if rep:
            for name, res in results.items():
                out.setdefault(name, []).append(res)
    return out


def _spawn(kind: str, drivers: int, reps: int, episodes: int) -> dict[str, list[dict[str, Any]]]:
    # ``-m`` from the repository root makes the package importable without an install.
    cmd = [
        sys.executable, "-m", "benchmarks.bench_sumo", "--worker", kind,
        "--drivers", str(drivers), "--reps", str(reps), "--episodes", str(episodes),
    ]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"worker {kind} failed:\n{done.stdout}\n{done.stderr}")
    # libsumo may print a warning line on import; the JSON is the last line.
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Parse arguments; run the workers (or one worker) and print the table."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--drivers", type=int, nargs="+", default=[50, 500])
    p.add_argument("--reps", type=int, default=15, help="repetitions per configuration (median)")
    p.add_argument("--episodes", type=int, default=4, help="episodes per repetition")
    p.add_argument("--worker", choices=["libsumo", "traci", "ring"], help=argparse.SUPPRESS)
    p.add_argument("--ring", action="store_true",
                   help="benchmark the congestible ring (networks/ring9_n{N}) instead of highway9")
    p.add_argument("--json", type=Path, help="also write the raw results here")
    a = p.parse_args(argv)
    if a.worker:
        print(json.dumps(worker(a.worker, a.drivers[0], a.reps, a.episodes)))
        return 0

    if a.ring:
        return ring_table(a)
    rows = []
    everything: dict[str, Any] = {}
    for n in a.drivers:
        res = _spawn("libsumo", n, a.reps, a.episodes) | _spawn("traci", n, a.reps, a.episodes)
        everything[str(n)] = res
        med = {k: float(np.median([r["step"] for r in v])) for k, v in res.items()}
        rst = {k: float(np.median([r["reset"] for r in v])) for k, v in res.items()}
        # Overheads are paired: the configurations of one repetition ran back to back in one
        # process, so their ratio cancels the machine's drift; the median is over repetitions.
        for name, (top, base) in {"ovh l/raw": ("learning", "raw"), "ovh l/raw+lc": ("learning", "raw+lc"),
                                  "ovh b/raw": ("backend", "raw")}.items():
            med[name] = float(np.median([a["step"] / b["step"] - 1 for a, b in zip(res[top], res[base])]))
        req = sum(r["requested"] for r in res["backend"])
        comp = sum(r["completed"] for r in res["backend"])
        rows.append((n, med, rst, comp / req if req else float("nan"),
                     sum(r["collisions"] + r["teleports"] for r in res["backend"])))

    print(f"highway9, T={T} decisions x {DECISION_INTERVAL:g} s, step {STEP_LENGTH:g} s; "
          f"median of {a.reps} reps x {a.episodes} episodes; ms per decision step")
    head = (f"{'drivers':>7} {'raw':>8} {'raw+lc':>8} {'backend':>8} {'learning':>8} {'traci+l':>8} "
            f"{'ovh l/raw':>9} {'ovh l/lc':>9} {'ovh b/raw':>9} {'traci/lib':>9} {'reset b':>8} {'reset tr':>9} "
            f"{'done/req':>8} {'col+tel':>7}")
    print(head)
    for n, med, rst, frac, bad in rows:
        print(
            f"{n:>7} {med['raw'] * 1e3:>8.3f} {med['raw+lc'] * 1e3:>8.3f} "
            f"{med['backend'] * 1e3:>8.3f} {med['learning'] * 1e3:>8.3f} {med['traci+learning'] * 1e3:>8.3f} "
            f"{med['ovh l/raw']:>9.1%} {med['ovh l/raw+lc']:>9.1%} {med['ovh b/raw']:>9.1%} "
            f"{med['traci+learning'] / med['learning']:>9.1f} {rst['backend'] * 1e3:>8.1f} "
            f"{rst['traci'] * 1e3:>9.1f} {frac:>8.1%} {bad:>7d}"
        )
    print("raw: plain libsumo stepping; raw+lc: plus random changeLane; backend: SumoHighway with random")
    print("targets; learning: the QUICR learning loop on SumoHighway (libsumo); traci+l: the same over TraCI.")
    print("ovh l/raw: the learning system's overhead per decision step over raw libsumo stepping; ovh l/lc: over")
    print("raw stepping with the same kind of lane changes; medians of per-repetition (paired) ratios.")
    if a.json:
        a.json.write_text(json.dumps(everything, indent=1))
    return 0


def ring_table(a: argparse.Namespace) -> int:
    """The ring's table: the learning loop against raw libsumo, paired per repetition."""
    print(f"ring9_n{{N}}, T={T} decisions x {DECISION_INTERVAL:g} s, step {STEP_LENGTH:g} s; "
          f"median of {a.reps} reps x {a.episodes} episodes; ms per decision step")
    print(f"{'drivers':>7} {'raw':>8} {'raw+lc':>8} {'learning':>8} {'ovh l/raw':>9} {'IQR l/raw':>15} {'ovh l/lc':>9} "
          f"{'reset raw':>9} {'reset l':>8}")
    everything: dict[str, Any] = {}
    for n in a.drivers:
        res = _spawn("ring", n, a.reps, a.episodes)
        everything[str(n)] = res
        med = {k: float(np.median([r["step"] for r in v])) for k, v in res.items()}
        rst = {k: float(np.median([r["reset"] for r in v])) for k, v in res.items()}
        ratios = {base: np.array([x["step"] / y["step"] - 1 for x, y in zip(res["learning"], res[base])])
                  for base in ("raw", "raw+lc")}
        ovh = {base: float(np.median(r)) for base, r in ratios.items()}
        q1, q3 = np.percentile(ratios["raw"], [25, 75])
        print(f"{n:>7} {med['raw'] * 1e3:>8.3f} {med['raw+lc'] * 1e3:>8.3f} {med['learning'] * 1e3:>8.3f} "
              f"{ovh['raw']:>9.1%} {f'[{q1:.1%}, {q3:.1%}]':>15} {ovh['raw+lc']:>9.1%} {rst['raw'] * 1e3:>9.1f} "
              f"{rst['learning'] * 1e3:>8.1f}")
    print("raw: plain libsumo on the ring (same routes, placements, steps); raw+lc: plus random changeLane;")
    print("learning: QUICR on the calibrated table with SumoRing, the final interval's flow measured.")
    print("ovh: the learning loop's overhead per decision step; medians of per-repetition (paired) ratios;")
    print("IQR: their interquartile range (the machine's noise).")
    if a.json:
        a.json.write_text(json.dumps(everything, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
