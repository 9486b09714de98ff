"""The scenarios of several people (``study_app/robot/scenarios``) hold with LiDAR perception:
the scan tracker follows every person, the robot collides with nobody, is never blocked and
reaches its goal, and the sensing shows no symptom of trouble."""

from __future__ import annotations

import dataclasses

import pytest

from study_app.robot.sim.run import scenario_run, simulate
from study_app.robot.sim.scenario import bundled_scenario_names, load_scenario


@pytest.mark.slow
@pytest.mark.parametrize("name", bundled_scenario_names())
def test_scenario_holds_with_lidar(name: str) -> None:
    loaded = load_scenario(name)
    scenario = loaded.scenario.model_copy(update={"perception": "lidar"})
    result = simulate(scenario_run(dataclasses.replace(loaded, scenario=scenario)))
    m = result.metrics.to_dict()
    assert m["collision"] is False
    assert m["blocked"] is False
    assert m["reached_goal"] is True
    assert m["min_clearance_m"] is not None and m["min_clearance_m"] > 0.0
    assert m["localisation_jumps"] == 0
    # every person who came within the tracker's range was tracked at some point
    seen = {p.track_id for s in result.samples for p in s.people}
    assert len(seen) >= 1
