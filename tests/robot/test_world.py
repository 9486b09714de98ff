"""The store map: geometry of docs/paper.md §6 and validation of map files."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from study_app.robot.world import bundled_map_names, load_world

STORE = "senft2020_store"


def test_bundled_store_has_the_papers_aisles_and_places() -> None:
    world = load_world(STORE)
    assert STORE in bundled_map_names()
    assert world.aisle_names == ("left", "right")
    for name in ("left", "right"):
        aisle = world.aisle(name)
        assert aisle.width_m == pytest.approx(0.95)
        assert aisle.length_m == pytest.approx(6.0)
    for place in (
        "top_of_left_aisle",
        "top_of_right_aisle",
        "bottom_of_left_aisle",
        "bottom_of_right_aisle",
        *(f"task{t}_product{p}" for t in (1, 2, 3) for p in (1, 2, 3)),
    ):
        assert place in world.place_names
        pose = world.place(place).pose
        assert world.is_free(pose.x_m, pose.y_m)


def test_short_corridors_are_1_5_m_wide() -> None:
    world = load_world(STORE)
    # the north corridor runs between the central shelves' top (7.5) and the north wall (9.0)
    assert world.wall_distance(2.0, 8.25) == pytest.approx(0.75)
    assert not world.is_free(2.0, 4.5)  # inside the central shelves


def test_aisle_frame_round_trips_and_left_is_left_of_travel() -> None:
    aisle = load_world(STORE).aisle("left")
    x, y = aisle.from_frame(2.0, 0.3)
    s, lateral = aisle.to_frame(x, y)
    assert (s, lateral) == pytest.approx((2.0, 0.3))
    ux, uy = aisle.direction
    nx, ny = aisle.left_normal
    assert ux * ny - uy * nx == pytest.approx(1.0)  # left normal is CCW of travel
    assert aisle.heading_rad == pytest.approx(-math.pi / 2)


def test_occupancy_grid_has_5_cm_cells_and_matches_geometry() -> None:
    world = load_world(STORE)
    grid = world.grid
    assert grid.resolution_m == pytest.approx(0.05)
    assert grid.shape == (180, 78)
    assert not grid.is_occupied(0.475, 4.5)
    assert grid.is_occupied(2.0, 4.5)
    assert grid.is_occupied(-1.0, 4.5)
    # the aisle is 95 cm: 19 free cells across its middle
    row, _ = grid.cell_of(0.5, 4.5)
    free_cols = [c for c in range(0, 25) if not grid.occupied[row, c]]
    assert len(free_cols) == 19


def test_wall_distance_in_the_aisle() -> None:
    world = load_world(STORE)
    assert world.wall_distance(0.475, 4.5) == pytest.approx(0.475)
    assert world.wall_distance(0.2, 4.5) == pytest.approx(0.2)
    assert world.nearest_wall_point(0.8, 4.5) == pytest.approx((0.95, 4.5))


def _write_map(tmp_path: Path, text: str) -> Path:
    original = (
        Path(__file__).parents[2] / "study_app" / "robot" / "maps" / f"{STORE}.toml"
    ).read_text()
    path = tmp_path / "map.toml"
    path.write_text(text.format(original=original) if "{original}" in text else text)
    return path


def test_a_path_to_an_own_map_file_loads(tmp_path: Path) -> None:
    path = _write_map(tmp_path, "{original}")
    assert load_world(path).aisle_names == ("left", "right")
    assert load_world(str(path)).name == STORE


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda t: t.replace("width_m = 0.95", "width_m = 1.2", 1), "aisles.left.width_m"),
        (lambda t: t.replace("x_m = 0.475\ny_m = 7.9", "x_m = 2.0\ny_m = 4.0", 1), "places."),
        (lambda t: t.replace('name = "left"', 'name = "left"\ncolour = 3', 1), "colour"),
        (lambda t: t.replace("width_m = 0.95", 'width_m = "wide"', 1), "width_m"),
        (lambda t: t + "\n[[[", "not valid TOML"),
    ],
)
def test_bad_map_files_raise_value_error_naming_the_key(tmp_path: Path, edit, key: str) -> None:
    original = (
        Path(__file__).parents[2] / "study_app" / "robot" / "maps" / f"{STORE}.toml"
    ).read_text()
    path = tmp_path / "bad.toml"
    path.write_text(edit(original))
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        load_world(path)


def test_unknown_map_name_and_lookups_are_value_errors() -> None:
    with pytest.raises(ValueError, match="unknown map"):
        load_world("no_such_store")
    with pytest.raises(ValueError, match="not found"):
        load_world("/nonexistent/map.toml")
    world = load_world(STORE)
    with pytest.raises(ValueError, match="unknown aisle"):
        world.aisle("middle")
    with pytest.raises(ValueError, match="unknown place"):
        world.place("till")
