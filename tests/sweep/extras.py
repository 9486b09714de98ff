"""``sweep --extra`` functions for the tests (they run in the pool's workers)."""

from __future__ import annotations

from typing import Any

from study_app.robot.sim.run import SimResult


def ticks_and_waiting(result: SimResult) -> dict[str, Any]:
    """Columns only the full telemetry gives: how long, and how long in the 'wait' phase."""
    phases = [s.phase for s in result.samples]
    return {
        "ticks": len(phases),
        "wait_s": round(0.1 * phases.count("wait"), 6),
        "last_phase": phases[-1],
        "never": None,
    }


def not_a_scalar(result: SimResult) -> dict[str, Any]:
    return {"phases": [s.phase for s in result.samples]}


def dies_on_seed_2(result: SimResult) -> dict[str, Any]:
    """A worker that dies (as if killed or out of memory) on one cell."""
    if result.run.seed == 2:
        import os

        os._exit(3)
    return {}
