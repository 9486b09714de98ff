"""The app's edge of the robot link: strict JSON, payloads checked by kind with the field named,
t_s that must increase, and the controller's credential rule (token, else loopback only)."""

from __future__ import annotations

import math
from typing import Any

import pytest

from study_app.robot.link import messages as m
from study_app.robot.link.edge import EventEdge, event_from_dict
from study_app.robot.link.interface import Fault, MessageRefused, TaskDone, Telemetry
from study_app.robot.link.server import check_credentials


def _sample(t_s: float = 1.0, **changes: Any) -> dict[str, Any]:
    sample: dict[str, Any] = {
        "t_s": t_s,
        "robot_pose": {"x_m": 0.4, "y_m": 7.0, "theta_rad": -1.57},
        "robot_velocity": {"vx_mps": 0.0, "vy_mps": -0.5, "omega_radps": 0.0},
        "command": {"vx_mps": 0.5, "vy_mps": 0.0, "omega_radps": 0.0},
        "phase": "free",
    }
    sample.update(changes)
    return sample


def _telemetry(sample: dict[str, Any]) -> dict[str, Any]:
    return {"task_ref": "task-1", "activity": "task", "sample": sample}


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_json_numbers_are_refused(token: str) -> None:
    text = '{"type": "event", "kind": "telemetry", "seq": 3, "payload": {"x": ' + token + "}}"
    with pytest.raises(m.MessageError, match="not valid JSON"):
        m.parse_server_message(text)
    # ... but the envelope is still read, so the event keeps its place in the seq sequence
    assert m.event_envelope(text) == ("telemetry", 3, None)


def test_a_valid_sample_becomes_a_typed_event_with_defaults_filled() -> None:
    event = EventEdge().admit("telemetry", _telemetry(_sample()), 1)
    assert isinstance(event, Telemetry) and event.task_ref == "task-1"
    assert event.sample["rotation_state"] == "none" and event.sample["people"] == []


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"robot_pose": {"x_m": 1e9, "y_m": 0.0, "theta_rad": 0.0}}, "robot_pose.x_m"),
        ({"robot_velocity": {"vx_mps": 300.0, "vy_mps": 0.0, "omega_radps": 0.0}}, "vx_mps"),
        ({"t_s": -5.0}, "t_s"),
        ({"phase": "dancing"}, "phase"),
        ({"rotation_state": "spinning"}, "rotation_state"),
        ({"step_side": "up"}, "step_side"),
        ({"command": None}, "command"),
        ({"tracking_lost": "no"}, "tracking_lost"),
    ],
)
def test_a_bad_sample_is_refused_naming_the_field(change: dict[str, Any], named: str) -> None:
    event = EventEdge().admit("telemetry", _telemetry(_sample(**change)), 7)
    assert isinstance(event, MessageRefused)
    assert named in event.reason and event.seq == 7 and event.task_ref == "task-1"


def test_a_missing_required_field_is_refused() -> None:
    sample = _sample()
    del sample["robot_velocity"]
    event = EventEdge().admit("telemetry", _telemetry(sample), 2)
    assert isinstance(event, MessageRefused) and "robot_velocity" in event.reason


def test_t_s_must_increase_per_instance() -> None:
    edge = EventEdge()
    assert isinstance(edge.admit("telemetry", _telemetry(_sample(2.0))), Telemetry)
    refused = edge.admit("telemetry", _telemetry(_sample(2.0)))
    assert isinstance(refused, MessageRefused) and "must increase" in refused.reason
    assert isinstance(edge.admit("telemetry", _telemetry(_sample(2.1))), Telemetry)
    edge.reset()  # a new controller instance may start its clock again
    assert isinstance(edge.admit("telemetry", _telemetry(_sample(0.1))), Telemetry)


def test_task_done_keeps_what_the_robot_sent_of_the_metrics() -> None:
    event = EventEdge().admit(
        "task_done", {"task_ref": "task-1", "samples": 3, "metrics": {"collision": False}}
    )
    assert isinstance(event, TaskDone) and event.metrics == {"collision": False}
    null = EventEdge().admit("task_done", {"task_ref": "task-1", "metrics": None})
    assert isinstance(null, TaskDone) and null.metrics is None
    bad = EventEdge().admit("task_done", {"task_ref": "task-1", "metrics": {"crossing_s": -1}})
    assert isinstance(bad, MessageRefused) and "crossing_s" in bad.reason


def test_a_fault_may_leave_out_the_task_ref() -> None:
    event = event_from_dict("fault", {"message": "bumper pressed"})
    assert isinstance(event, Fault) and event.task_ref is None
    assert event.payload == {"message": "bumper pressed", "task_ref": None}


def test_payload_dicts_of_typed_events_are_json() -> None:
    event = EventEdge().admit("telemetry", _telemetry(_sample()))
    assert m.encode(event.payload)  # no NaN, nothing that is not JSON
    assert all(math.isfinite(v) for v in event.payload["sample"]["robot_pose"].values())


class _Peer:
    def __init__(self, host: str) -> None:
        self.remote_address = (host, 50000)


@pytest.mark.parametrize("host", ["127.0.0.1", "127.3.4.5", "::1", "::ffff:127.0.0.1"])
def test_without_a_token_only_loopback_clients_are_served(host: str) -> None:
    assert check_credentials(_Peer(host), None, None) is None


@pytest.mark.parametrize("host", ["192.168.1.20", "10.0.0.7", "::ffff:192.168.1.20", "fe80::1"])
def test_without_a_token_other_machines_are_refused(host: str) -> None:
    refusal = check_credentials(_Peer(host), None, None)
    assert refusal is not None and "--token" in refusal


def test_with_a_token_it_must_match_from_anywhere() -> None:
    peer = _Peer("192.168.1.20")
    assert check_credentials(peer, "s3cret", "s3cret") is None
    assert "wrong token" in str(check_credentials(peer, "guess", "s3cret"))
    assert "needs a token" in str(check_credentials(_Peer("127.0.0.1"), None, "s3cret"))
