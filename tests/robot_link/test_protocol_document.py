"""docs/robot-protocol.md, the message models and the committed JSON Schemas say the same thing.

Each field table of the document (marked ``<!-- fields: NAME -->``) must list exactly the model's
fields with the same required/optional split; every JSON example must be a valid message; the
schemas in docs/robot-protocol/schemas/ must be what ``study-app robot schema`` generates now,
and each must be linked from the document.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest
from pydantic import BaseModel

from study_app.robot.link import messages as m
from tests.robot_link._harness import study_app_command

ROOT = Path(__file__).parents[2]
DOCUMENT = ROOT / "docs" / "robot-protocol.md"
SCHEMAS = ROOT / "docs" / "robot-protocol" / "schemas"

MODELS: dict[str, type[BaseModel]] = {
    **{f"command.{name}": model for name, model in m.COMMAND_MODELS.items()},
    **{f"ack.{name}": model for name, model in m.ACK_MODELS.items()},
    **{f"event.{kind}": model for kind, model in m.PAYLOAD_MODELS.items()},
    "ack.error": m.ErrorReply,
    "state": m.RobotStateBody,
    "sample": m.TelemetrySampleBody,
    "pose": m.PoseBody,
    "twist": m.TwistBody,
    "tracked_person": m.TrackedPersonBody,
    "person_truth": m.PersonTruthBody,
    "metrics": m.CrossingMetricsBody,
    "condition": m.ConditionBody,
}


def _tables(text: str) -> dict[str, dict[str, bool]]:
    """NAME -> {field: required} for every marked table of the document."""
    tables: dict[str, dict[str, bool]] = {}
    for match in re.finditer(r"<!-- fields: ([\w.]+) -->\n((?:\|.*\n)+)", text):
        rows = match.group(2).strip().splitlines()[2:]  # header and separator
        fields: dict[str, bool] = {}
        for row in rows:
            cells = [c.strip() for c in row.strip("|").split("|")]
            names = re.findall(r"`(\w+)`", cells[0])
            required = cells[2]
            exceptions = set(re.findall(r"`(\w+)` no", required))
            for name in names:
                fields[name] = required.startswith("yes") and name not in exceptions
        tables[match.group(1)] = fields
    return tables


@pytest.fixture(scope="module")
def document() -> str:
    return DOCUMENT.read_text(encoding="utf-8")


def test_every_model_has_its_table(document: str) -> None:
    assert set(_tables(document)) == set(MODELS)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_the_table_lists_the_models_fields(document: str, name: str) -> None:
    table = _tables(document)[name]
    model = MODELS[name]
    expected = {field: info.is_required() for field, info in model.model_fields.items()}
    assert set(table) == set(expected), f"{name}: document and model list different fields"
    wrong = {f for f in expected if table[f] != expected[f]}
    assert not wrong, f"{name}: required differs for {sorted(wrong)}"


def _examples(text: str) -> list[list[dict[str, Any]]]:
    blocks = re.findall(r"```json\n(.*?)```", text, flags=re.S)
    decoder = json.JSONDecoder()
    out = []
    for block in blocks:
        objects, index = [], 0
        while index < len(block):
            if block[index].isspace():
                index += 1
                continue
            value, index = decoder.raw_decode(block, index)
            objects.append(value)
        out.append(objects)
    return out


def test_every_json_example_is_a_valid_message(document: str) -> None:
    checked = 0
    for block in _examples(document):
        previous: str | None = None
        bad_command = False  # an example of a refused command: its error reply must follow
        for message in block:
            text = json.dumps(message)
            if message["type"] == "event":
                event = m.parse_server_message(text)
                assert isinstance(event, m.WireEvent)
                m.parse_payload(event.kind, event.payload)
            elif message["type"] == "ack":
                reply = m.parse_server_message(text)
                assert isinstance(reply, m.Ack)
                if reply.ok:
                    assert previous is not None, f"an ok ack without its command: {message}"
                    m.check_ack(previous, reply)
                else:
                    m.ErrorReply.model_validate(message)
                    bad_command = False
            else:
                assert not bad_command, "an invalid command example without its error reply"
                try:
                    previous = m.parse_command(text).type
                except m.MessageError:
                    previous, bad_command = None, True
            checked += 1
        assert not bad_command, "an invalid command example without its error reply"
    assert checked >= 20


def test_the_committed_schemas_are_the_generated_ones(document: str) -> None:
    generated = m.protocol_schemas()
    committed = {p.name.removesuffix(".schema.json"): p for p in SCHEMAS.glob("*.schema.json")}
    assert set(committed) == set(generated), "run: study-app robot schema --out " + str(SCHEMAS)
    for name, path in committed.items():
        assert json.loads(path.read_text(encoding="utf-8")) == generated[name], (
            f"{path.name} is stale; run: study-app robot schema --out docs/robot-protocol/schemas"
        )
        assert f"(robot-protocol/schemas/{name}.schema.json)" in document, f"{name} not linked"


def test_the_schema_command_prints_them() -> None:
    result = subprocess.run(
        [*study_app_command(), "robot", "schema"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout) == m.protocol_schemas()


def test_the_document_states_the_version_and_the_limits(document: str) -> None:
    assert f"**version {m.PROTOCOL_VERSION}**" in document
    assert f"**revision {m.PROTOCOL_REVISION}**" in document
    for phase in m.PHASES:
        assert f"`{phase}`" in document
    assert f"{m.MAX_COORDINATE_M:g} ... {m.MAX_COORDINATE_M:g} m" in document
    assert f"{m.MAX_SPEED_MPS:g} ... {m.MAX_SPEED_MPS:g} m/s" in document
    assert f"{m.MAX_ANGULAR_SPEED_RADPS:g} ... {m.MAX_ANGULAR_SPEED_RADPS:g} rad/s" in document
