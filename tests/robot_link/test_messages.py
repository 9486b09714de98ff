"""The protocol's message layer: valid commands parse, bad ones fail naming the problem."""

from __future__ import annotations

import json

import pytest

from study_app.robot.link import messages as m
from study_app.robot.link.interface import TaskSpec


def test_every_command_type_parses_into_its_model() -> None:
    samples = {
        "hello": {"protocol_version": 1, "client_id": "abc"},
        "configure": {"condition": {"rotation": True, "slide": False}},
        "go_to": {"place": "top_of_left_aisle"},
        "start_task": {"task_ref": "t1", "aisle": "left", "robot_waits_at": "top_of_left_aisle"},
        "stop": {},
        "heartbeat": {},
        "resume": {"after_seq": 12},
    }
    assert set(samples) == set(m.COMMAND_TYPES)
    for number, (kind, fields) in enumerate(samples.items()):
        command = m.parse_command(json.dumps({"type": kind, "id": number, **fields}))
        assert command.type == kind
        assert command.id == number


def test_configure_carries_a_condition() -> None:
    command = m.parse_command(
        '{"type":"configure","id":"c-1","condition":{"rotation":false,"slide":true}}'
    )
    condition = command.condition.to_condition()
    assert (condition.rotation, condition.slide) == (False, True)
    assert command.id == "c-1"


def test_start_task_round_trips_a_task_spec() -> None:
    spec = TaskSpec(
        task_ref="s3/t2",
        aisle="right",
        robot_waits_at="top_of_right_aisle",
        pedestrian={"speed_mps": 1.0, "side": "right"},
        faults={"tracking_dropout_s": 2.0},
        seed=4,
    )
    text = m.encode(m.command_message("start_task", 7, **spec.to_dict()))
    assert m.parse_command(text).to_task_spec() == spec


@pytest.mark.parametrize(
    ("text", "message_id", "words"),
    [
        ("not json", None, "not valid JSON"),
        ("[1, 2]", None, "must be a JSON object"),
        ('{"id": 3}', 3, "has no 'type'"),
        ('{"type": "fly", "id": 4}', 4, "unknown command type 'fly'"),
        ('{"type": "go_to", "id": 5}', 5, "go_to: field 'place' is required"),
        ('{"type": "go_to", "id": 6, "place": "x", "speed": 2}', 6, "unknown field 'speed'"),
        (
            '{"type": "configure", "id": 7, "condition": {"rotation": "yes", "slide": true}}',
            7,
            "field 'condition.rotation'",
        ),
        ('{"type": "heartbeat", "id": -1}', None, "field 'id'"),
        ('{"type": "heartbeat", "id": true}', None, "non-negative integer or a string"),
        ('{"type": "resume", "id": 8, "after_seq": -2}', 8, "after_seq"),
        (
            '{"type": "start_task", "id": 9, "aisle": "left"}',
            9,
            "field 'task_ref' is required",
        ),
    ],
)
def test_bad_commands_fail_naming_the_problem(
    text: str, message_id: int | None, words: str
) -> None:
    with pytest.raises(m.MessageError) as info:
        m.parse_command(text)
    assert words in str(info.value)
    assert info.value.message_id == message_id


def test_oversized_and_non_utf8_messages_are_refused() -> None:
    with pytest.raises(m.MessageError, match="larger than"):
        m.parse_command(b" " * (m.MAX_MESSAGE_BYTES + 1))
    with pytest.raises(m.MessageError, match="UTF-8"):
        m.parse_command(b"\xff\xfe")


def test_server_messages_parse_and_reject_client_only_kinds() -> None:
    reply = m.parse_server_message(m.encode(m.ack(3, state={"busy": False})))
    assert isinstance(reply, m.Ack)
    assert reply.ok and reply.body()["state"] == {"busy": False}
    refusal = m.parse_server_message(m.encode(m.error_reply(None, "no")))
    assert isinstance(refusal, m.Ack) and not refusal.ok and refusal.error == "no"
    event = m.parse_server_message(m.encode(m.event_message("arrived", {"place": "p"}, 5)))
    assert isinstance(event, m.WireEvent) and event.seq == 5 and event.payload == {"place": "p"}
    with pytest.raises(m.MessageError, match="kind"):
        m.parse_server_message('{"type":"event","kind":"connection_lost","payload":{},"seq":1}')
    with pytest.raises(ValueError, match="unknown event kind"):
        m.event_message("teleported", {}, 1)


def test_command_message_refuses_to_build_an_invalid_command() -> None:
    with pytest.raises(ValueError, match="place"):
        m.command_message("go_to", 1)


def test_encode_refuses_nan() -> None:
    with pytest.raises(ValueError):
        m.encode({"x": float("nan")})
