"""Someone overtaking the robot from behind in the 95 cm aisle (``LET_PASS``).

Two faults met in the scenario grid's ``overtaking`` cells once the walker's speed became
physically smooth (its delay rose from 2.9-3.6 s to 3.9-5.4 s):

* the robot, carried past its step-aside spot by the base's lag, drove back to it - 6 cm at
  up to 0.14 m/s towards the person behind, who stepped back out of its way;
* the walker took a robot walking away from them for a standing one: they turned their
  shoulders for the gap 1.3 m behind it and crab-walked there at 0.7 m/s, too slow for the
  robot to see someone overtaking (its threshold: 0.15 m/s faster than itself).
"""

from __future__ import annotations

import pytest

from study_app.robot.planner.phases import Phase
from study_app.robot.sim.run import scenario_run, simulate
from study_app.robot.sim.scenario import parse_scenario

OVERTAKER = (
    'rotation = "{rotation}"\nslide = "{slide}"\nseed = {seed}\nmax_s = 60\n'
    '[[people]]\nenter_s = 1.0\nfrom = "top"\noffset_m = {offset}\nspeed_mps = {speed}\n'
)


@pytest.mark.parametrize(
    ("rotation", "slide", "seed", "offset", "speed"),
    [
        ("on", "on", 0, 0.1, 1.3),
        ("off", "off", 1, 0.1, 1.3),
        ("on", "off", 2, -0.1, 1.5),
        ("off", "on", 3, 0.0, 1.1),
    ],
)
def test_the_robot_lets_an_overtaker_by_without_reversing_at_them(
    rotation: str, slide: str, seed: int, offset: float, speed: float
) -> None:
    text = OVERTAKER.format(rotation=rotation, slide=slide, seed=seed, offset=offset, speed=speed)
    result = simulate(scenario_run(parse_scenario(text)))
    lane = result.world.aisle("left")
    let_pass = [s for s in result.samples if s.phase == Phase.LET_PASS]
    assert let_pass, "the overtaker was not seen overtaking"
    # the robot drives down the aisle (+s in its frame); standing aside for them it never
    # goes back up it, towards the person behind (1 cm of localisation jitter allowed)
    along_m = [lane.to_frame(s.robot_pose.x_m, s.robot_pose.y_m)[0] for s in let_pass]
    furthest_m = along_m[0]
    for s_m in along_m:
        furthest_m = max(furthest_m, s_m)
        assert s_m > furthest_m - 0.01, f"reversed {furthest_m - s_m:.3f} m towards them"
    person = result.metrics.people[0]
    assert person.got_past and not person.collision
    assert person.delay_s is not None and person.delay_s < 4.0, person.delay_s
    # and nobody stepped back out of the robot's way
    assert all(
        s.person_truth is None or s.person_truth.behaviour != "make_way" for s in result.samples
    )
