"""``study-app robot-check`` passes every check on the ROS 2 node over an omni base the project
did not write (``outside_base.py``, from docs/ros2.md alone: best-effort /odom and /scan, a
360-degree LiDAR 0.10 m ahead of the base, one real-looking person, no ground truth) - the
crossing judged from the node's tracked people (issue 20)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.robot_link._harness import study_app_command
from tests.ros2._harness import RosProcess, fresh_domain_id, ros_env, start_all, stop_all

pytestmark = [pytest.mark.ros2, pytest.mark.slow]


@pytest.mark.timeout(400)
def test_robot_check_passes_on_the_node_over_an_outside_base() -> None:
    domain = fresh_domain_id()
    base = RosProcess(
        ["-m", "tests.ros2.outside_base"],
        domain_id=domain,
        ready="outside base ready",
        command=[sys.executable],
    )
    robot = RosProcess(
        ["robot", "--ros2", "--port", "0", "--param", "laser_x_m:=0.1"],
        domain_id=domain,
        ready="listening on ws://",
    )
    start_all(base, robot)
    try:
        url = robot.ready_line.split("listening on ")[1].split()[0]
        result = subprocess.run(
            [*study_app_command(), "robot-check", url, "--json"],
            capture_output=True,
            text=True,
            timeout=360,
            env=ros_env(domain),
        )
    finally:
        logs = stop_all(robot, base)
    report = json.loads(result.stdout)
    checks = {c["name"]: c for c in report["checks"]}
    failed = {n: (c["detail"], c.get("fix")) for n, c in checks.items() if not c["passed"]}
    assert len(checks) == 15 and not failed, (failed, logs[-2000:])
    assert result.returncode == 0
    # wire revision 3: the node refuses bad overrides naming the key, keeping its condition
    assert checks["overrides"]["passed"]
    assert "condition slide + rotation shown" in str(checks["crossing checked"]["detail"])
