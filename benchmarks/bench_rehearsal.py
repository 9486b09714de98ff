"""How long does ``study-app rehearse`` take? (issue 22: 24 participants should take <= 90 s)

Runs the real command (``study-app rehearse --json``, the simulated robot in fast mode, the
app under uvicorn, the analysis and report at the end) ``--runs`` times in a fresh folder each
and reports the median wall time, the spread, the seconds per participant, the CPU seconds of
all the rehearsal's processes (the figure that others' load does not stretch; split into the
rehearse process and the child processes it started, as the command reports it), the wall
time of the sessions and of the analysis, and the load average of the machine before and
after (it is shared: read the wall times with it).

Run: ``.venv/bin/python benchmarks/bench_rehearsal.py [--participants 24] [--runs 3] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

PROJECT_DIR = Path(__file__).resolve().parents[1]


def _study_app() -> str:
    beside = Path(sys.executable).with_name("study-app")
    return str(beside) if beside.exists() else "study-app"


def run_once(participants: int, seed: int) -> dict[str, Any]:
    """One rehearsal in a scratch folder: its wall time and what it reported."""
    with tempfile.TemporaryDirectory(prefix="bench-rehearsal-") as scratch:
        started = time.perf_counter()
        cpu_before = resource.getrusage(resource.RUSAGE_CHILDREN)
        done = subprocess.run(
            [
                _study_app(),
                "rehearse",
                "--participants",
                str(participants),
                "--seed",
                str(seed),
                "--out",
                str(Path(scratch) / "out"),
                "--json",
            ],
            capture_output=True,
            text=True,
            cwd=PROJECT_DIR,
            check=False,
        )
        wall_s = time.perf_counter() - started
        cpu_after = resource.getrusage(resource.RUSAGE_CHILDREN)
    # CPU seconds of every process of the rehearsal - `study-app rehearse` and whatever it
    # started and waited for (RUSAGE_CHILDREN counts the children's children once reaped):
    # unlike the wall time, not stretched by the others sharing the machine.
    cpu_s = (cpu_after.ru_utime - cpu_before.ru_utime) + (cpu_after.ru_stime - cpu_before.ru_stime)
    if done.returncode != 0:
        raise SystemExit(f"rehearse failed ({done.returncode}):\n{done.stderr[-2000:]}")
    outcome = json.loads(done.stdout)
    if len(outcome["completed"]) != participants:
        raise SystemExit(f"only {len(outcome['completed'])} of {participants} completed")
    timing = outcome.get("timing") or {}
    return {
        "wall_s": wall_s,
        "cpu_s": cpu_s,
        # the split the command reports itself: its own process (app, simulated robot and
        # participants: one GIL, one core), the processes it started, and its phases' walls
        "rehearse_process_cpu_s": timing.get("cpu_s"),
        "child_processes_cpu_s": timing.get("children_cpu_s"),
        "sessions_wall_s": timing.get("sessions_wall_s"),
        "analysis_wall_s": timing.get("analysis_wall_s"),
        "tasks_run": outcome["tasks_run"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=24)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()
    runs = []
    for number in range(args.runs):
        runs.append(run_once(args.participants, args.seed + number))
        if not args.json:
            run = runs[-1]
            print(
                f"run {number + 1}: {run['wall_s']:.1f} s ({run['sessions_wall_s']} s sessions, "
                f"{run['analysis_wall_s']} s analysis), {run['cpu_s']:.1f} s CPU "
                f"({run['rehearse_process_cpu_s']} s in the rehearse process, "
                f"{run['child_processes_cpu_s']} s in its children); "
                f"load average now {os.getloadavg()[0]:.1f}",
                file=sys.stderr,
            )
    walls = [run["wall_s"] for run in runs]
    median_s = statistics.median(walls)
    median_cpu_s = statistics.median(run["cpu_s"] for run in runs)
    result = {
        "participants": args.participants,
        "runs": args.runs,
        "wall_s": walls,
        "median_s": median_s,
        "min_s": min(walls),
        "max_s": max(walls),
        "median_s_per_participant": median_s / args.participants,
        "cpu_s": [run["cpu_s"] for run in runs],
        "median_cpu_s": median_cpu_s,
        "rehearse_process_cpu_s": [run["rehearse_process_cpu_s"] for run in runs],
        "child_processes_cpu_s": [run["child_processes_cpu_s"] for run in runs],
        "sessions_wall_s": [run["sessions_wall_s"] for run in runs],
        "analysis_wall_s": [run["analysis_wall_s"] for run in runs],
        "crossings_per_run": runs[0]["tasks_run"],
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"rehearse --participants {args.participants}: median {median_s:.1f} s "
            f"(min {min(walls):.1f}, max {max(walls):.1f}, {args.runs} runs), "
            f"{median_s / args.participants:.2f} s per participant, {median_cpu_s:.1f} s CPU; "
            "load average "
            f"{load_before[0]:.1f} before, {result['load_average_after'][0]:.1f} after"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
