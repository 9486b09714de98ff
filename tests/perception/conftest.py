"""Shared fixtures of the perception tests: the store and its likelihood field (built once)."""

from __future__ import annotations

import pytest

from study_app.robot.params import PerceptionParams
from study_app.robot.perception import LikelihoodField
from study_app.robot.world import World, load_world


@pytest.fixture(scope="session")
def store() -> World:
    return load_world("senft2020_store")


@pytest.fixture(scope="session")
def field(store: World) -> LikelihoodField:
    return LikelihoodField.for_world(store, resolution_m=PerceptionParams().mcl_field_resolution_m)
