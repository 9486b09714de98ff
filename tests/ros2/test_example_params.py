"""The example parameters file of docs/ros2 names only parameters the node declares, with
their types (a typo there would be silently ignored by ROS)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from study_app.robot.ros2.node import TOPICS, NodeSettings

yaml = pytest.importorskip("yaml")  # comes with the [ros2] extra
EXAMPLE = Path(__file__).parents[2] / "docs" / "ros2" / "study_app_controller.example.yaml"


def test_the_example_names_the_nodes_parameters() -> None:
    params = yaml.safe_load(EXAMPLE.read_text(encoding="utf-8"))["study_app_controller"][
        "ros__parameters"
    ]
    settings = {f.name: f.default for f in dataclasses.fields(NodeSettings)}
    declared = {**settings, **TOPICS}
    assert set(params) == set(declared)
    for name, value in params.items():
        assert type(value) is type(declared[name]), name
