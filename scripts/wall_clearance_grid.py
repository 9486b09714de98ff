"""Minimum footprint-to-shelf clearance over the crossing grid, and the phase it happens in.

Runs the crossing grid (tests/sweeps/crossing_grid.toml, or a part of it) on the honest simulated
base and prints, per run, the minimum wall clearance with the planner phase, rotation state,
localisation error across the aisle and the lateral velocity at that tick; then the
distribution (min, 5th percentile, median) and the minimum per phase.

    PYTHONPATH=$PWD python scripts/wall_clearance_grid.py [--seeds 0 1 2 3] [--perception lidar]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from collections import defaultdict

import numpy as np

from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.run import SimRun, simulate
from study_app.robot.types import Condition
from study_app.robot.world import load_world

CONDITIONS = [
    Condition.from_switches(rotation=r, slide=s) for r in (True, False) for s in (True, False)
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.8, 1.0, 1.2, 1.4, 1.6])
    ap.add_argument("--sides", nargs="+", default=["left", "right", "same"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--perception", default=None)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    store = load_world("senft2020_store")
    aisle = store.aisle("left")
    rows = []
    by_phase: dict[str, list[float]] = defaultdict(list)
    for cond, v, side, seed in itertools.product(CONDITIONS, args.speeds, args.sides, args.seeds):
        res = simulate(
            SimRun(
                world=store,
                condition=cond,
                walker=PedestrianSpec(speed_mps=v, side=side),
                seed=seed,
                perception=args.perception,
            )
        )
        samples = [s for s in res.samples if s.clearance_wall_m is not None]
        phase_min: dict[str, float] = {}
        for s in samples:
            key = f"{s.phase}/{s.rotation_state}"
            phase_min[key] = min(phase_min.get(key, math.inf), s.clearance_wall_m)
        for k, c in phase_min.items():
            by_phase[k].append(c)
        worst = min(samples, key=lambda s: s.clearance_wall_m)
        _, lat_true = aisle.to_frame(worst.robot_pose.x_m, worst.robot_pose.y_m)
        loc_err = None
        if worst.localisation is not None:
            _, lat_est = aisle.to_frame(worst.localisation.x_m, worst.localisation.y_m)
            loc_err = lat_est - lat_true
        row = {
            "run": f"rot{int(cond.rotation)}-slide{int(cond.slide)}-{v}-{side}-{seed}",
            "min_wall_m": round(worst.clearance_wall_m, 4),
            "t_s": round(worst.t_s - res.samples[0].t_s, 2),
            "phase": worst.phase,
            "rotation": worst.rotation_state,
            "heading_deg": round(math.degrees(worst.robot_pose.theta_rad), 1),
            "loc_err_lat_m": None if loc_err is None else round(loc_err, 4),
            "safety": worst.safety_reason,
            "metric": res.metrics.min_wall_clearance_m,
        }
        rows.append(row)
        if not args.json:
            print(json.dumps(row), flush=True)
    values = np.array([r["min_wall_m"] for r in rows])
    summary = {
        "runs": len(rows),
        "min_m": round(float(values.min()), 4),
        "p5_m": round(float(np.percentile(values, 5)), 4),
        "median_m": round(float(np.median(values)), 4),
        "worst_run": min(rows, key=lambda r: r["min_wall_m"]),
        "min_by_phase_m": {k: round(min(c), 4) for k, c in sorted(by_phase.items())},
    }
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
