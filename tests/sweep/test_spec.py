"""Sweep files: validation names the key at fault; expansion, order and stable cell hashes."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from study_app.sweep.spec import SweepError, cell_hash, load_sweep, parse_sweep

BASE = """
scenarios = ["two_people", "crossing"]
seeds = { from = 1, count = 3 }
[axes]
"planner.step_start_distance_m" = [3.0, 4.0]
condition = ["rotation=on,slide=on", "rotation=off,slide=off"]
"""


def test_the_grid_is_scenarios_x_axes_x_seeds_in_order() -> None:
    sweep = parse_sweep(BASE)
    cells = sweep.cells
    assert len(cells) == 2 * 2 * 2 * 3
    assert [c.scenario for c in cells[:12]] == ["two_people"] * 12
    assert [c.seed for c in cells[:3]] == [1, 2, 3]
    first = cells[0]
    assert dict(first.values) == {
        "planner.step_start_distance_m": 3.0,
        "condition": "rotation=on,slide=on",
    }
    assert first.document["robot"]["planner"]["step_start_distance_m"] == 3.0
    assert (first.document["rotation"], first.document["slide"]) == ("on", "on")
    off = cells[3]
    assert (off.document["rotation"], off.document["slide"]) == ("off", "off")
    assert len({c.key for c in cells}) == len(cells)


def test_hashes_are_stable_and_follow_the_content() -> None:
    a, b = parse_sweep(BASE), parse_sweep(BASE)
    assert [c.key for c in a.cells] == [c.key for c in b.cells]
    # the same cell in another sweep (other axes around it) has the same hash
    other = parse_sweep(
        'scenarios = ["crossing"]\nseeds = [2]\n[fixed]\n"planner.step_start_distance_m" = 4.0\n'
        'condition = "rotation=off,slide=off"\n'
    )
    wanted = next(
        c
        for c in a.cells
        if c.scenario == "crossing"
        and c.seed == 2
        and dict(c.values)["planner.step_start_distance_m"] == 4.0
        and dict(c.values)["condition"].startswith("rotation=off")
    )
    assert other.cells[0].key == wanted.key
    # pinned: the SHA-256 of the canonical JSON (sorted keys, no spaces), computed apart
    canonical = (
        '{"document":{"robot":{"planner":{"step_start_distance_m":4.0}},"seed":2},'
        '"kind":"crossing","scenario":"crossing"}'
    )
    pinned = hashlib.sha256(canonical.encode()).hexdigest()[:16]
    assert pinned == "46279187b630bfe8"  # `printf '%s' CANONICAL | sha256sum`
    document = {"robot": {"planner": {"step_start_distance_m": 4.0}}, "seed": 2}
    assert cell_hash("crossing", "crossing", document) == pinned
    assert cell_hash("crossing", "crossing", {**document, "seed": 3}) != pinned


@pytest.mark.parametrize(
    ("text", "named"),
    [
        (BASE.replace("planner.step_start", "planner.stepstart"), "robot.planner.stepstart"),
        (BASE.replace("[3.0, 4.0]", "[3.0, -4.0]"), "robot.planner.step_start_distance_m"),
        (BASE.replace("rotation=off,slide=off", "rotation=off"), "condition"),
        (BASE + '"people.speed_mps" = [9.0]\n', "people[0].speed_mps"),
        (BASE + '"walker.speed_mps" = [1.0]\n', "walker.*"),
        (BASE + "seed = [1]\n", "seed"),
        (BASE.replace("seeds = { from = 1, count = 3 }", "seeds = [1, 1]"), "seeds"),
        (BASE.replace("seeds =", "seedz ="), "seedz"),
        (BASE.replace('"two_people"', '"no_such_scenario"'), "no_such_scenario"),
        (BASE + "nonsense = []\n", "axes.nonsense"),
        (BASE + '"map.x" = [1]\n', "map.x"),
        ('scenarios = ["crossing"]\nseeds = [1]\n[fixed]\n"people.speed_mps" = 1.0\n', "walker"),
        (
            'scenarios = ["crossing"]\nseeds = [1]\n[fixed]\ninitial_pose = "unknown"\n'
            'perception = "model"\n',
            "initial_pose",
        ),
        ('scenarios = ["crossing"]\nseeds = [1]\n[axes]\nx = [1, "a"]\n', "axes.x"),
        (
            'scenarios = ["crossing"]\nseeds = [1]\n[axes]\nmax_s = [1]\n[fixed]\nmax_s = 2\n',
            "max_s",
        ),
    ],
    ids=[
        "unknown-parameter",
        "bad-value",
        "bad-condition",
        "bad-person-value",
        "walker-on-a-scenario",
        "seed-as-key",
        "seed-twice",
        "unknown-top-key",
        "unknown-scenario",
        "unknown-scenario-key",
        "key-into-a-value",
        "people-on-the-crossing",
        "lost-without-lidar",
        "mixed-types",
        "axis-and-fixed",
    ],
)
def test_a_bad_sweep_is_refused_naming_the_key(text: str, named: str) -> None:
    with pytest.raises(SweepError) as caught:
        parse_sweep(text)
    assert named in str(caught.value)


def test_scenario_files_and_maps_are_relative_to_the_sweep_file(tmp_path: Path) -> None:
    (tmp_path / "lab").mkdir()
    (tmp_path / "lab" / "aisle.toml").write_text(
        "aisle_width_m = 1.1\n[[people]]\nspeed_mps = 1.0\n[[people]]\nenter_s = 3.0\n",
        encoding="utf-8",
    )
    sweep_file = tmp_path / "lab" / "sweep.toml"
    sweep_file.write_text(
        'scenarios = ["aisle.toml"]\nseeds = [4]\n[axes]\n"people[1].speed_mps" = [0.8, 1.4]\n',
        encoding="utf-8",
    )
    cells = load_sweep(sweep_file).cells
    assert [c.document["people"][1]["speed_mps"] for c in cells] == [0.8, 1.4]
    assert all(c.document["people"][0]["speed_mps"] == 1.0 for c in cells)
    assert cells[0].base_dir == str(tmp_path / "lab")
    with pytest.raises(SweepError, match="has 2 people"):
        parse_sweep(
            'scenarios = ["aisle.toml"]\nseeds = [4]\n[axes]\n"people[2].speed_mps" = [1.0]\n',
            sweep_dir=tmp_path / "lab",
        )
    with pytest.raises(SweepError, match="not found"):
        load_sweep(tmp_path / "none.toml")


def test_a_map_path_in_the_sweep_is_relative_to_it_and_not_part_of_the_hash(
    tmp_path: Path,
) -> None:
    """The same sweep in two folders: the same hashes, each running its own folder's map."""
    keys = []
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "store.toml").write_text("# a map\n", encoding="utf-8")
        sweep_file = tmp_path / folder / "sweep.toml"
        sweep_file.write_text(
            'scenarios = ["crossing"]\nseeds = [1]\n[fixed]\nmap = "store.toml"\n',
            encoding="utf-8",
        )
        cell = load_sweep(sweep_file).cells[0]
        assert cell.document["map"] == str((tmp_path / folder / "store.toml").resolve())
        keys.append(cell.key)
    assert keys[0] == keys[1]
