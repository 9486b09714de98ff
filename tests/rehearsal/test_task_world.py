"""The map a stored task is measured on is built once per map file version (~25 ms a task)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from study_app.robot.world import load_world
from study_app.services.robot_link import world_of

BUNDLED = Path(__file__).resolve().parents[2] / "study_app/robot/maps/senft2020_store.toml"


def test_the_same_map_is_built_once() -> None:
    first = world_of("senft2020_store")
    assert world_of("senft2020_store") is first
    fresh = load_world("senft2020_store")
    assert first.segments == fresh.segments
    assert first.place_names == fresh.place_names


def test_a_map_file_changed_on_disk_is_loaded_again(tmp_path: Path) -> None:
    copy = tmp_path / "store.toml"
    shutil.copy(BUNDLED, copy)
    before = world_of(str(copy))
    assert world_of(str(copy)) is before
    text = copy.read_text()
    assert 'name = "senft2020_store"' in text
    copy.write_text(text.replace('name = "senft2020_store"', 'name = "edited_store"', 1))
    stat = copy.stat()
    os.utime(copy, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    after = world_of(str(copy))
    assert after is not before
    assert after.name == "edited_store"
