"""Read a ROS map_server map: the YAML file and its occupancy image (PGM, PNG, ...).

A lab maps its mock store with SLAM (slam_toolbox, cartographer) and saves it with
``ros2 run nav2_map_server map_saver_cli``: a YAML file naming an image, its resolution and
the world pose of the image's lower-left pixel. The YAML's keys, as Nav2's map_server reads
them (nav2_map_server/src/map_io.cpp):

``image``            the image file, relative to the YAML (required)
``resolution``       metres per pixel (required)
``origin``           [x, y, yaw] of the lower-left pixel's corner, metres / radians (required)
``negate``           0 (default): white is free, black occupied; 1: the other way round
``occupied_thresh``  a pixel is occupied when its occupancy is above this (default 0.65)
``free_thresh``      ... and free when below this (default 0.25); between: unknown
``mode``             ``trinary`` (default), ``scale`` or ``raw``

A pixel's occupancy is ``(255 - v) / 255`` (``v / 255`` with ``negate``); colour pixels use
the mean of their channels, and a fully transparent pixel is unknown. In ``raw`` mode the
value is the occupancy in percent (0-100; above 100 unknown).

For the robot only *free* matters: unknown cells are never driven into, so they count as
occupied here. A rotated map (origin yaw not 0) is refused: the rest of the system, like most
of Nav2, draws maps axis-aligned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from study_app.robot.world import OccupancyGrid


class MapServerError(ValueError):
    """A map_server YAML or image that cannot be used; the message names file and key."""


@dataclass(frozen=True, slots=True)
class MapServerMap:
    """A map_server map as read: the free cells and what they came from.

    ``free[row, col]`` is True for a free cell; row 0 is the *bottom* row of the image
    (y = ``origin_y_m``), so it indexes like :class:`~study_app.robot.world.OccupancyGrid`.
    """

    yaml_path: Path
    image_path: Path
    resolution_m: float
    origin_x_m: float
    origin_y_m: float
    free: np.ndarray
    unknown: np.ndarray

    def occupancy_grid(self) -> OccupancyGrid:
        """Occupied = not free (unknown included): what the robot may not drive into."""
        return OccupancyGrid(self.resolution_m, self.origin_x_m, self.origin_y_m, ~self.free)

    @property
    def size_m(self) -> tuple[float, float]:
        rows, cols = self.free.shape
        return (cols * self.resolution_m, rows * self.resolution_m)


_MODES = ("trinary", "scale", "raw")


def read_map_server_yaml(path: str | Path) -> MapServerMap:
    """Read a map_server YAML and its image.

    Raises
    ------
    MapServerError
        A missing file, a missing or wrong key (named), an image that cannot be decoded.
    """
    import yaml

    yaml_path = Path(path)
    if not yaml_path.is_file():
        raise MapServerError(f"map file not found: {yaml_path}")
    try:
        data = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise MapServerError(f"{yaml_path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise MapServerError(f"{yaml_path}: expected a mapping of keys (image, resolution, ...)")

    def need(key: str) -> object:
        if key not in data:
            raise MapServerError(f"{yaml_path}: missing key {key!r}")
        return data[key]

    def number(key: str, default: float | None = None) -> float:
        value = need(key) if default is None else data.get(key, default)
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise MapServerError(f"{yaml_path}: {key} must be a number, got {value!r}")
        return float(value)

    image = need("image")
    if not isinstance(image, str) or not image:
        raise MapServerError(f"{yaml_path}: image must be a file name, got {image!r}")
    resolution = number("resolution")
    if resolution <= 0:
        raise MapServerError(f"{yaml_path}: resolution must be > 0 m per pixel, got {resolution}")
    origin = need("origin")
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in origin)
    ):
        raise MapServerError(f"{yaml_path}: origin must be [x, y, yaw], got {origin!r}")
    if abs(float(origin[2])) > 1e-9:
        raise MapServerError(
            f"{yaml_path}: origin yaw {origin[2]} rad: rotated maps are not supported; "
            "save the map with yaw 0 (the map frame axis-aligned with the image)"
        )
    negate = data.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise MapServerError(f"{yaml_path}: negate must be 0 or 1, got {negate!r}")
    occupied_thresh = number("occupied_thresh", 0.65)
    free_thresh = number("free_thresh", 0.25)
    if not 0.0 <= free_thresh <= occupied_thresh <= 1.0:
        raise MapServerError(
            f"{yaml_path}: need 0 <= free_thresh <= occupied_thresh <= 1, got "
            f"free_thresh {free_thresh}, occupied_thresh {occupied_thresh}"
        )
    mode = data.get("mode", "trinary")
    if mode not in _MODES:
        raise MapServerError(f"{yaml_path}: mode must be one of {_MODES}, got {mode!r}")

    image_path = Path(image) if Path(image).is_absolute() else yaml_path.parent / image
    values, alpha = _read_image(image_path)
    if mode == "raw":
        occupancy = values / 100.0
        unknown = values > 100
    else:
        scaled = values / _max_value(values)
        occupancy = scaled if negate else 1.0 - scaled
        unknown = np.zeros(values.shape, dtype=bool)
    if alpha is not None:
        unknown |= alpha == 0
    free = (occupancy < free_thresh) & ~unknown
    occupied = (occupancy > occupied_thresh) & ~unknown
    unknown |= ~free & ~occupied
    if not free.any():
        raise MapServerError(
            f"{image_path}: no free cell (free_thresh {free_thresh}, negate {int(bool(negate))}): "
            "is negate right?"
        )
    # image row 0 is the top of the map; the grid's row 0 is its bottom (y = origin y)
    return MapServerMap(
        yaml_path=yaml_path,
        image_path=image_path,
        resolution_m=resolution,
        origin_x_m=float(origin[0]),
        origin_y_m=float(origin[1]),
        free=np.ascontiguousarray(free[::-1]),
        unknown=np.ascontiguousarray(unknown[::-1]),
    )


def _max_value(values: np.ndarray) -> float:
    """255 for 8-bit images, 65535 for 16-bit ones (PGM's maxval is applied on reading)."""
    return 65535.0 if values.dtype == np.uint16 else 255.0


def _read_image(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Grey values (rows top to bottom) and the alpha channel if the image has one."""
    if not path.is_file():
        raise MapServerError(f"map image not found: {path}")
    raw = path.read_bytes()
    if raw[:2] in (b"P5", b"P2"):
        return _read_pgm(raw, path), None
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as img:
            img.load()
            alpha = None
            if img.mode in ("RGBA", "LA", "PA") or "transparency" in img.info:
                alpha = np.asarray(img.convert("RGBA"))[:, :, 3]
            if img.mode in ("I;16", "I;16B", "I;16L"):
                grey = np.asarray(img, dtype=np.uint16)
            else:
                rgb = np.asarray(img.convert("RGB"), dtype=np.float64)
                # map_server averages the colour channels
                grey = np.rint(rgb.mean(axis=2)).astype(np.uint8)
    except (UnidentifiedImageError, OSError) as exc:
        raise MapServerError(f"{path}: not an image map_server reads ({exc})") from None
    return grey, alpha


def _read_pgm(raw: bytes, path: Path) -> np.ndarray:
    """Netpbm greymap, binary (P5) or plain (P2), 8 or 16 bit; '#' comments allowed."""
    tokens: list[bytes] = []
    pos = 2
    while len(tokens) < 3:
        while pos < len(raw) and raw[pos : pos + 1].isspace():
            pos += 1
        if pos < len(raw) and raw[pos : pos + 1] == b"#":
            while pos < len(raw) and raw[pos : pos + 1] not in (b"\n", b"\r"):
                pos += 1
            continue
        start = pos
        while pos < len(raw) and not raw[pos : pos + 1].isspace():
            pos += 1
        if start == pos:
            raise MapServerError(f"{path}: truncated PGM header")
        tokens.append(raw[start:pos])
    try:
        width, height, maxval = (int(t) for t in tokens)
    except ValueError:
        raise MapServerError(f"{path}: PGM header is not 'width height maxval'") from None
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise MapServerError(f"{path}: PGM size {width}x{height}, maxval {maxval} is not valid")
    count = width * height
    if raw[:2] == b"P5":
        pos += 1  # the single whitespace byte after maxval
        dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
        body = raw[pos : pos + count * dtype.itemsize]
        if len(body) < count * dtype.itemsize:
            raise MapServerError(f"{path}: PGM has fewer pixels than {width}x{height}")
        values = np.frombuffer(body, dtype=dtype).astype(np.float64)
    else:
        try:
            values = np.array(raw[pos:].split()[:count], dtype=np.float64)
        except ValueError:
            raise MapServerError(f"{path}: plain PGM pixels are not numbers") from None
        if values.size < count:
            raise MapServerError(f"{path}: PGM has fewer pixels than {width}x{height}")
    # to the full 8- or 16-bit range, as map_server's image reader does
    full = 65535 if maxval > 255 else 255
    scaled = np.rint(values * (full / maxval))
    return scaled.reshape(height, width).astype(np.uint16 if full > 255 else np.uint8)
