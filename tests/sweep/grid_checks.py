"""``--extra`` columns for the project's grids: what needs a run's whole telemetry.

``verdicts``: the app's verdict on the task from the telemetry without ``person_truth`` (what
a real robot sends: its tracked ``people[]``) against the verdict with it (issue 20), computed
in the worker where the samples are (tests/robot/_verdicts.py).
"""

from __future__ import annotations

from typing import Any

from study_app.robot.sim.run import SimResult
from tests.robot._verdicts import judge, without_truth


def verdicts(result: SimResult) -> dict[str, Any]:
    where = {"world": result.world, "aisle": result.run.aisle, "condition": result.run.condition}
    truth, with_truth, _ = judge(result.samples, **where)
    tracked, from_tracks, check = judge(without_truth(result.samples), **where)
    gap = (
        None
        if from_tracks.crossing_s is None or with_truth.crossing_s is None
        else abs(from_tracks.crossing_s - with_truth.crossing_s)
    )
    return {
        "sources": f"{with_truth.person_source}/{from_tracks.person_source}",
        "verdict_agrees": tracked == truth,
        "tracked_reasons": "; ".join(check.reasons),
        "tracked_crossing_undecided": from_tracks.crossing_undecided,
        "collision_agrees": from_tracks.collision == with_truth.collision,
        "crossing_gap_s": gap,
        # contacts and proxemics are measured on the tracks without truth (issue 20)
        "contacts_agree": (from_tracks.contacts, from_tracks.moving_contacts)
        == (with_truth.contacts, with_truth.moving_contacts),
        "personal_space_gap_s": abs(from_tracks.personal_space_s - with_truth.personal_space_s),
    }
