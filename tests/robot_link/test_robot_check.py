"""``study-app robot-check``: our own ``study-app robot`` passes every check, so does the robot
written from the document alone, and a robot that breaks a rule fails that check with its fix."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Callable

import pytest

from tests.robot_link._harness import RobotServerProcess, study_app_command
from tests.robot_link.independent_robot import IndependentRobot, Misbehaviour

pytestmark = pytest.mark.slow


def _check(url: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*study_app_command(), "robot-check", url, "--json", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def _checks(result: subprocess.CompletedProcess[str]) -> dict[str, dict[str, object]]:
    report = json.loads(result.stdout)
    return {c["name"]: c for c in report["checks"]}


@pytest.mark.timeout(300)
def test_our_robot_passes_every_check(
    robot_server_factory: Callable[..., RobotServerProcess],
) -> None:
    server = robot_server_factory(fast=True)
    # a revision-3 condition: the switches and two parameters, checked in the crossing
    settings = ("--set", "planner.cruise_speed_mps=0.45", "--set", "planner.rotation_angle_deg=45")
    result = _check(server.url, "--no-slide", *settings)
    assert result.returncode == 0, result.stdout + result.stderr
    checks = _checks(result)
    assert len(checks) == 15 and all(c["passed"] for c in checks.values()), checks
    assert "(revision 3 form)" in str(checks["configure"]["detail"])
    assert "3 bad overrides refused" in str(checks["overrides"]["detail"])
    shown = "condition no slide + rotation + planner.cruise_speed_mps=0.45,"
    assert shown in str(checks["crossing checked"]["detail"])
    assert "PASS" in result.stderr  # the table, as the checks ran


@pytest.mark.timeout(300)
def test_our_robot_with_a_token_refuses_wrong_and_missing_ones(tmp_path: object) -> None:
    server = RobotServerProcess(fast=True, token="lab-secret").start()
    try:
        result = _check(server.url, "--token", "lab-secret")
        assert result.returncode == 0, result.stdout + result.stderr
        assert "wrong and missing token" in str(_checks(result)["refused hellos"]["detail"])
        refused = _check(server.url)  # no token
        assert refused.returncode == 1
        hello = _checks(refused)["hello"]
        assert not hello["passed"] and "needs a token" in str(hello["detail"])
    finally:
        log = server.stop()
    assert "refused a connection from 127.0.0.1" in log and "needs a token" in log


@pytest.mark.timeout(300)
def test_the_independent_robot_passes_every_check() -> None:
    robot = IndependentRobot().start()
    try:
        result = _check(robot.url)
        # it says no protocol_revision: revision 1, the switches only
        faster = _check(robot.url, "--set", "planner.cruise_speed_mps=0.8")
    finally:
        robot.stop()
    assert result.returncode == 0, result.stdout + result.stderr
    assert "revision 1" in str(_checks(result)["overrides"]["detail"])
    assert faster.returncode == 1
    configure = _checks(faster)["configure"]
    assert "revision 1" in str(configure["detail"])
    assert "planner.cruise_speed_mps" in str(configure["detail"])


@pytest.mark.timeout(300)
def test_a_robot_that_breaks_a_rule_fails_with_the_fix() -> None:
    robot = IndependentRobot(Misbehaviour(wrong_condition_ack=True, nan_sample_at=20)).start()
    try:
        result = _check(robot.url)
    finally:
        robot.stop()
    assert result.returncode == 1
    checks = _checks(result)
    configure = checks["configure"]
    assert not configure["passed"] and "echo in the configure ack" in str(configure["fix"])
    assert checks["task"]["skipped"]  # needs a configured robot
    assert json.loads(result.stdout)["passed"] is False


def test_a_bad_url_is_bad_input() -> None:
    result = subprocess.run(
        [*study_app_command(), "robot-check", "http://robot:80"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2 and "ws://" in result.stderr
