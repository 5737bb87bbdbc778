"""Count STAY decisions that SUMO nevertheless moved (issue 10, defect 2).

A ``changeLane`` request stays active for ``lane_change_duration``; with a duration
longer than ``decision_interval``, a change refused at one decision could happen
during a later one after the driver chose STAY. This trains QUICR on the
``sumo_highway`` scenario (highway9) with 500 drivers, a 30 s duration and a 10 s
interval, and counts the STAY actions after which the driver's lane changed.

Run from the repository root: ``python benchmarks/stay_moves.py [EPISODES] [DURATION]``
(defaults 20 and 30.0).
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

from quicr_traffic import scenario as scenario_io
from quicr_traffic.road import STAY
from quicr_traffic.sumo.training import run_sumo


def main() -> int:
    episodes = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    duration = float(sys.argv[2]) if len(sys.argv) > 2 else 30.0
    path = Path(__file__).resolve().parents[1] / "scenarios" / "sumo_highway.toml"
    s = scenario_io.with_overrides(scenario_io.load(path), episodes=episodes, seeds=1, drivers=(500,))
    s = replace(s, options=replace(s.sumo, lane_change_duration=duration, decision_interval=10.0))
    counts = {"stays": 0, "moved": 0}

    def on_episode(e, played) -> None:
        stay = played.actions == STAY
        moved = played.roads[:, 1:] != played.roads[:, :-1]
        counts["stays"] += int(stay.sum())
        counts["moved"] += int((stay & moved).sum())

    started = time.perf_counter()
    table, _ = run_sumo(s, "quicr", 500, 0, on_episode=on_episode)
    print(f"500 drivers, {episodes} episodes, lane_change_duration {duration:g} s, decision_interval 10 s: "
          f"{counts['stays']} STAY decisions, {counts['moved']} of them moved; "
          f"{int(table['requested_shifts'].sum())} changes requested, {int(table['completed_shifts'].sum())} "
          f"completed ({time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
