"""A lab's own map (issue 20, item 3): a ROS map_server map (YAML + PGM/PNG) with an aisles
file, and ``study-app map check``.

Every image here is written by the test itself, byte by byte or with Pillow, and the store is
rasterised with matplotlib's point-in-polygon test: nothing of the map reading code checks
itself.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from study_app.cli.main import main
from study_app.robot.map_server import MapServerError, read_map_server_yaml
from study_app.robot.metrics import crossing_metrics
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.simulator import StoreSimulation
from study_app.robot.types import Condition
from study_app.robot.world import World, load_world
from tests.robot.test_simulator import run_until_idle

STORE_TOML = Path(__file__).parents[2] / "study_app" / "robot" / "maps" / "senft2020_store.toml"


def write_pgm(path: Path, pixels: np.ndarray, *, maxval: int = 255, plain: bool = False) -> None:
    """A Netpbm greymap, rows top to bottom, written here (not by the project's code)."""
    rows, cols = pixels.shape
    header = f"{'P2' if plain else 'P5'}\n# written by the test\n{cols} {rows}\n{maxval}\n"
    if plain:
        body = "\n".join(" ".join(str(int(v)) for v in row) for row in pixels).encode() + b"\n"
    else:
        body = pixels.astype(">u2" if maxval > 255 else np.uint8).tobytes()
    path.write_bytes(header.encode() + body)


def write_yaml(
    path: Path, image: str, *, resolution: float, origin: tuple, **extra: object
) -> None:
    lines = [f"image: {image}", f"resolution: {resolution}", f"origin: {list(origin)}"]
    lines += [f"{key}: {value}" for key, value in extra.items()]
    path.write_text("\n".join(lines) + "\n")


def rasterised_store(resolution_m: float, origin: tuple[float, float], size: tuple[int, int]):
    """The paper's store as map_saver writes it: 254 free, 0 occupied, 205 unknown (outside),
    image rows top to bottom; inside/outside from matplotlib, not from our world code."""
    data = tomllib.loads(STORE_TOML.read_text())
    cols, rows = size
    cx = origin[0] + (np.arange(cols) + 0.5) * resolution_m
    cy = origin[1] + (np.arange(rows) + 0.5) * resolution_m
    points = np.column_stack([g.ravel() for g in np.meshgrid(cx, cy)])
    inside = MplPath(data["boundary"]["points"]).contains_points(points)
    shelves = np.zeros(len(points), dtype=bool)
    for shelf in data["shelves"]:
        shelves |= MplPath(shelf["points"]).contains_points(points)
    free = (inside & ~shelves).reshape(rows, cols)
    outside = (~inside).reshape(rows, cols)
    pixels = np.where(free, 254, np.where(outside, 205, 0))
    return pixels[::-1], data


def write_aisles_file(path: Path, data: dict, *, occupancy_map: str, drop_place: str = "") -> None:
    lines = ['name = "lab_store"', f'occupancy_map = "{occupancy_map}"']
    for aisle in data["aisles"]:
        lines += [
            "[[aisles]]",
            f'name = "{aisle["name"]}"',
            f"top = {aisle['top']}",
            f"bottom = {aisle['bottom']}",
            f"width_m = {aisle['width_m']}",
        ]
    for name, place in data["places"].items():
        if name != drop_place:
            lines.append(f"[places.{name}]")
            lines += [f"{key} = {json.dumps(value)}" for key, value in place.items()]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def lab_map(tmp_path: Path) -> Path:
    """The store as a lab's SLAM map: 5 cm cells, an origin off the store's corner, and the
    aisles file beside it."""
    pixels, data = rasterised_store(0.05, (-0.5, -0.5), (98, 200))
    write_pgm(tmp_path / "store.pgm", pixels)
    write_yaml(
        tmp_path / "store.yaml",
        "store.pgm",
        resolution=0.05,
        origin=(-0.5, -0.5, 0.0),
        negate=0,
        occupied_thresh=0.65,
        free_thresh=0.196,
    )
    write_aisles_file(tmp_path / "store.aisles.toml", data, occupancy_map="store.yaml")
    return tmp_path / "store.aisles.toml"


def test_origin_resolution_and_the_image_row_order(tmp_path: Path) -> None:
    # 4 x 3 pixels; the top-left pixel occupied, everything else free
    pixels = np.full((3, 4), 254)
    pixels[0, 0] = 0
    write_pgm(tmp_path / "m.pgm", pixels)
    write_yaml(tmp_path / "m.yaml", "m.pgm", resolution=0.5, origin=(10.0, -2.0, 0.0))
    m = read_map_server_yaml(tmp_path / "m.yaml")
    assert m.free.shape == (3, 4) and m.size_m == (2.0, 1.5)
    grid = m.occupancy_grid()
    # the image's top-left pixel is the map's top-left corner: x 10.0-10.5, y -1.0..-0.5
    assert grid.is_occupied(10.25, -0.75)
    assert not grid.is_occupied(10.25, -1.75)  # bottom-left, origin's pixel
    assert not grid.is_occupied(11.75, -0.75)
    assert grid.is_occupied(9.9, -1.0)  # left of the map: outside counts as occupied


def test_thresholds_negate_and_unknown(tmp_path: Path) -> None:
    # occupancy (255 - v) / 255: 254 -> 0.004 free, 205 -> 0.196 unknown at free_thresh
    # 0.196 (map_saver's), 100 -> 0.61 unknown, 80 -> 0.69 occupied, 0 -> 1 occupied
    pixels = np.array([[254, 205, 100, 80, 0]])
    write_pgm(tmp_path / "m.pgm", pixels)
    write_yaml(tmp_path / "m.yaml", "m.pgm", resolution=0.1, origin=(0, 0, 0), free_thresh=0.196)
    m = read_map_server_yaml(tmp_path / "m.yaml")
    assert m.free.tolist() == [[True, False, False, False, False]]
    assert m.unknown.tolist() == [[False, True, True, False, False]]
    # negate: v / 255, so black is free; 80 -> 0.31 unknown at the default thresholds
    write_yaml(tmp_path / "n.yaml", "m.pgm", resolution=0.1, origin=(0, 0, 0), negate=1)
    n = read_map_server_yaml(tmp_path / "n.yaml")
    assert n.free.tolist() == [[False, False, False, False, True]]
    assert n.unknown.tolist() == [[False, False, True, True, False]]


@pytest.mark.parametrize("form", ["p5-16bit", "p2-plain", "png-alpha"])
def test_other_image_forms(tmp_path: Path, form: str) -> None:
    pixels = np.array([[254, 0], [254, 254]])
    if form == "p5-16bit":
        write_pgm(tmp_path / "m.pgm", pixels * 257, maxval=65535)
        image = "m.pgm"
    elif form == "p2-plain":
        write_pgm(tmp_path / "m.pgm", pixels // 2, maxval=127, plain=True)
        image = "m.pgm"
    else:
        from PIL import Image

        rgba = np.zeros((2, 2, 4), dtype=np.uint8)
        rgba[..., :3] = pixels[..., None]
        rgba[..., 3] = 255
        rgba[1, 1, 3] = 0  # transparent: unknown
        Image.fromarray(rgba, "RGBA").save(tmp_path / "m.png")
        image = "m.png"
    write_yaml(tmp_path / "m.yaml", image, resolution=0.1, origin=(0, 0, 0))
    m = read_map_server_yaml(tmp_path / "m.yaml")
    expected = [[True, form != "png-alpha"], [True, False]]  # bottom row first
    assert m.free.tolist() == expected


@pytest.mark.parametrize(
    ("yaml_text", "message"),
    [
        ("image: m.pgm\nresolution: 0.05\n", "missing key 'origin'"),
        ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n", "resolution must be > 0"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0.5]\n", "rotated maps"),
        ("image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", "map image not found"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0]\n", "origin must be [x, y, yaw]"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: fancy\n", "mode must be"),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nfree_thresh: 0.9\n",
            "free_thresh <= occupied_thresh",
        ),
    ],
)
def test_bad_map_server_files_name_the_problem(
    tmp_path: Path, yaml_text: str, message: str
) -> None:
    write_pgm(tmp_path / "m.pgm", np.full((2, 2), 254))
    (tmp_path / "m.yaml").write_text(yaml_text)
    with pytest.raises(MapServerError, match=message.replace("[", r"\[").replace("]", r"\]")):
        read_map_server_yaml(tmp_path / "m.yaml")


def test_the_store_round_trips_through_a_map_server_map(lab_map: Path, store: World) -> None:
    lab = load_world(lab_map)
    assert lab.is_grid_map and lab.aisle_names == store.aisle_names
    rng = np.random.default_rng(3)
    points = rng.uniform((0.0, 0.0), (3.9, 9.0), size=(500, 2))
    for x, y in points:
        assert lab.is_free(x, y) == store.is_free(x, y), (x, y)
        if store.is_free(x, y):
            # the store's walls lie on cell edges: the same distances
            assert lab.wall_distance(x, y) == pytest.approx(store.wall_distance(x, y), abs=1e-9)
    # the routing, the LiDAR localisation and the planner work on it: the same crossing
    runs = {}
    for name, world in (("store", store), ("lab", lab)):
        sim = StoreSimulation(world=world, seed=1)
        sim.set_condition(Condition.from_switches(rotation=True, slide=True))
        sim.start_task(aisle="left", pedestrian=PedestrianSpec(side="left"))
        run_until_idle(sim)
        runs[name] = crossing_metrics(
            sim.task_samples(), world=world, aisle="left", condition=sim.condition
        )
    lab_run, store_run = runs["lab"], runs["store"]
    assert lab_run.reached_goal and lab_run.person_got_past and not lab_run.collision
    assert lab_run.step_start_distance_m == pytest.approx(store_run.step_start_distance_m, abs=0.05)
    assert lab_run.heading_at_crossing_deg is not None
    assert 55.0 <= lab_run.heading_at_crossing_deg <= 65.0
    assert lab_run.time_to_goal_s == pytest.approx(store_run.time_to_goal_s, abs=0.3)


def _map_check(*args: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, dict]:
    code = main(["map", "check", *args, "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_map_check_accepts_the_store_and_its_map_server_copy(
    lab_map: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, report = _map_check(str(lab_map), capsys=capsys)
    assert code == 0 and report["ok"], report
    assert report["kind"] == "map_server" and report["resolution_m"] == 0.05
    assert report["aisles"]["left"]["free_width_middle_m"] == pytest.approx(0.95, abs=0.01)
    # the YAML alone finds its aisles file beside it
    code, report = _map_check(str(lab_map.with_name("store.yaml")), capsys=capsys)
    assert code == 0, report
    assert main(["map", "check", "senft2020_store"]) == 0


def _edit_pixels(folder: Path, edit) -> None:
    raw = (folder / "store.pgm").read_bytes()
    header, body = raw[: raw.index(b"255\n") + 4], raw[raw.index(b"255\n") + 4 :]
    pixels = np.frombuffer(body, dtype=np.uint8).reshape(200, 98).copy()
    edit(pixels)
    (folder / "store.pgm").write_bytes(header + pixels.tobytes())


def _paint(pixels: np.ndarray, x_m: tuple[float, float], y_m: tuple[float, float]) -> None:
    """Occupy the lab map's pixels whose centres lie in that box of the store."""
    cols = -0.5 + (np.arange(pixels.shape[1]) + 0.5) * 0.05
    rows = -0.5 + (pixels.shape[0] - 1 - np.arange(pixels.shape[0]) + 0.5) * 0.05
    in_x = (cols > x_m[0]) & (cols < x_m[1])
    in_y = (rows > y_m[0]) & (rows < y_m[1])
    pixels[np.ix_(in_y, in_x)] = 0


def test_map_check_names_every_problem(lab_map: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = lab_map.parent

    def block(pixels: np.ndarray) -> None:
        _paint(pixels, (0.0, 0.6), (4.0, 4.3))  # a box over the left aisle's centre line
        _paint(pixels, (2.9, 4.0), (2.95, 3.05))  # the right aisle walled off at y 3 m

    _edit_pixels(folder, block)
    data = tomllib.loads(STORE_TOML.read_text())
    write_aisles_file(lab_map, data, occupancy_map="store.yaml", drop_place="bottom_of_left_aisle")
    code, report = _map_check(str(lab_map), capsys=capsys)
    assert code == 2 and not report["ok"]
    problems = " | ".join(report["problems"])
    assert "aisle 'left': its centre line leaves free space" in problems
    assert "aisle 'right': its centre line leaves free space" in problems
    assert "unknown waypoint 'bottom_of_left_aisle'" in problems
    # the text form says the same on stderr, one problem a line
    assert main(["map", "check", str(lab_map)]) == 2
    err = capsys.readouterr().err
    assert "problem(s)" in err and "unknown waypoint 'bottom_of_left_aisle'" in err


def test_map_check_an_aisle_too_narrow_for_the_robot(
    lab_map: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def narrow(pixels: np.ndarray) -> None:
        # shelves 15 cm deeper on both sides of the left aisle over 1 m (away from its
        # middle): 0.65 m left, the centre line 0.325 m from each; the robot needs 0.282
        _paint(pixels, (0.0, 0.15), (5.5, 6.5))
        _paint(pixels, (0.80, 0.95), (5.5, 6.5))

    _edit_pixels(folder := lab_map.parent, narrow)
    code, report = _map_check(str(lab_map), capsys=capsys)
    assert code == 0, report
    assert report["aisles"]["left"]["narrowest_m"] == pytest.approx(0.65, abs=0.01)

    def narrower(pixels: np.ndarray) -> None:
        _paint(pixels, (0.15, 0.35), (5.5, 6.5))  # 0.45 m left, 0.125 m from the centre

    _edit_pixels(folder, narrower)
    code, report = _map_check(str(lab_map), capsys=capsys)
    assert code == 2
    problems = " | ".join(report["problems"])
    assert "aisle 'left': 0.45 m wide" in problems, problems
    assert "narrower than the robot (0.54 m) plus its wall margin" in problems


def test_a_map_server_yaml_without_aisles_says_what_is_missing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write_pgm(tmp_path / "lab.pgm", np.full((4, 4), 254))
    write_yaml(tmp_path / "lab.yaml", "lab.pgm", resolution=0.05, origin=(0, 0, 0))
    code, report = _map_check(str(tmp_path / "lab.yaml"), capsys=capsys)
    assert code == 2
    assert "no aisles file" in report["problems"][0] and "lab.aisles.toml" in report["problems"][0]
    # and the study's loaders refuse the bare YAML the same way
    with pytest.raises(ValueError, match="needs an aisles file"):
        load_world(tmp_path / "lab.yaml")
