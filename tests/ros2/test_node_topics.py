"""The node's outputs for a lab beside Nav2, over DDS (issue 20): /diagnostics once a second
with the localisation, tracking, inputs and safety, and cmd_vel as TwistStamped by parameter."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from tests.ros2._harness import RosGraph, pose_msg

pytestmark = [pytest.mark.ros2, pytest.mark.slow]


def test_diagnostics_and_a_stamped_cmd_vel(ros_graph: Callable[..., RosGraph]) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped, TwistStamped

    graph = ros_graph(base_args=["--no-person"], robot_args=["--param", "cmd_vel_stamped:=true"])
    probe = graph.probe
    assert probe is not None
    probe.record(DiagnosticArray, "/diagnostics")
    probe.record(TwistStamped, "/cmd_vel")
    probe.wait_for(
        lambda: len(probe.messages("/diagnostics")) >= 2, timeout_s=10.0, what="/diagnostics"
    )
    status = {s.name: s for s in probe.messages("/diagnostics")[-1][1].status}
    assert set(status) == {
        f"study_app_controller: {n}"
        for n in ("localisation", "people tracking", "inputs", "safety")
    }
    inputs = status["study_app_controller: inputs"]
    assert inputs.level == b"\x00" and inputs.message == "odom and scan fresh"
    values = {v.key: v.value for v in status["study_app_controller: localisation"].values}
    assert float(values["std_xy_m"]) < 0.2 and values["fit"] != ""

    goal = probe.publisher(PoseStamped, "/study_app/goal_pose")
    probe.wait_for(lambda: goal.get_subscription_count() > 0, timeout_s=20.0, what="the goal")
    goal.publish(pose_msg(PoseStamped, 1.5, 8.25, math.pi))
    probe.wait_for(
        lambda: len(probe.messages("/cmd_vel")) >= 5, timeout_s=10.0, what="a TwistStamped"
    )
    stamped = probe.messages("/cmd_vel")[-1][1]
    assert stamped.header.frame_id == "base_link" and stamped.header.stamp.sec > 0
