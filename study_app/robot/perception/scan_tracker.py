"""People tracking from a planar scan (paper Sec. 4.4): subtract the map, cluster, track.

The paper's three steps, "background subtraction, people detection, and people-tracking":

1. **Background subtraction**: a return closer to the map than ``scan_background_m`` (plus
   ``scan_background_per_m`` per metre of range: a heading error of the localisation moves
   far returns more) is the map, not a person.
2. **Detection**: the remaining returns, in beam order, are cut into clusters where
   neighbours are more than ``scan_cluster_gap_m`` apart; clusters of a person's width
   (``scan_person_min/max_width_m``) with enough returns are people. Shelf edges left by a
   slightly wrong pose are thin or few-pointed and do not pass. A LiDAR sees only the near
   side of a body, so the centroid of the returns is pushed away from the sensor by the
   mean depth of the visible arc of an elliptical body (breadth x depth, with the
   orientation that matches the width seen): pi/4 of the half chord through the centre.
   A cluster that background subtraction cut off at one end (a shoulder within the margin
   of a shelf: the next beam returned from the same surface, but as map) would pull that
   centroid off the shelf; it is placed by its uncut end and the body's size instead
   (:mod:`.body_fit`).
3. **Tracking**: one constant-velocity Kalman filter per person (the paper used a particle
   filter; with one Gaussian blob per person a Kalman filter is the same estimator at a
   fraction of the cost), Mahalanobis-gated global-nearest-neighbour association (Hungarian
   assignment), birth after ``scan_tracker_confirm_hits`` detections, death after
   ``scan_tracker_max_coast_s`` unseen (so an identity survives a 1 s occlusion: the gate
   grows with the predicted covariance while a track coasts).

People further than ``range_m`` (paper: 20 m) are not reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from study_app.robot.params import PerceptionParams
from study_app.robot.perception.body_fit import centre_from_uncut_end
from study_app.robot.perception.likelihood_field import LikelihoodField
from study_app.robot.perception.scan import LaserScan
from study_app.robot.types import PersonEstimate, Pose


@dataclass(frozen=True, slots=True)
class PersonDetection:
    """A human-size cluster of one scan: its estimated body centre (world frame)."""

    x_m: float
    y_m: float
    width_m: float
    points: int


@dataclass
class _Track:
    track_id: int
    x: np.ndarray  # [x, y, vx, vy]
    p: np.ndarray  # 4 x 4 covariance
    last_seen_s: float
    hits: int = 1
    confirmed: bool = False
    # walking away from the robot, and not close: losing them does not matter to it
    receding: bool = False
    history: list[float] = field(default_factory=list)


def foreground_points(
    scan: LaserScan, sensor: Pose, field_: LikelihoodField, params: PerceptionParams
) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 2) of the returns the map does not explain, and their beam indices."""
    returns = _scan_returns(scan, sensor, field_, params)
    keep = returns.foreground
    return returns.points[keep], returns.beams[keep]


@dataclass(frozen=True, slots=True)
class _Returns:
    """Every return of a scan in the world frame, and which of them the map does not explain."""

    points: np.ndarray  # (N, 2)
    beams: np.ndarray  # beam index of each
    ranges: np.ndarray  # its range (m)
    foreground: np.ndarray  # bool


def _scan_returns(
    scan: LaserScan, sensor: Pose, field_: LikelihoodField, params: PerceptionParams
) -> _Returns:
    sx, sy, idx = scan.points_sensor()
    if len(idx) == 0:
        return _Returns(np.zeros((0, 2)), idx, np.zeros(0), np.zeros(0, dtype=bool))
    c, s = math.cos(sensor.theta_rad), math.sin(sensor.theta_rad)
    wx = sensor.x_m + c * sx - s * sy
    wy = sensor.y_m + s * sx + c * sy
    ranges = scan.ranges_m[idx]
    margin = params.scan_background_m + params.scan_background_per_m * ranges
    keep = field_.distance_at(wx, wy) > margin
    return _Returns(np.column_stack((wx, wy)), idx, ranges, keep)


@dataclass(frozen=True, slots=True)
class ClusterCut:
    """Which ends of a cluster background subtraction cut off, and the returns past the cut
    (the next beams', dropped as map: the rest of the body, or the shelf behind it)."""

    first: bool
    last: bool
    beyond: np.ndarray  # (M, 2) world points


_NOT_CUT = ClusterCut(False, False, np.zeros((0, 2)))


def _cut_ends(
    returns: _Returns, groups: list[np.ndarray], beams: int, gap_m: float, reach_m: float
) -> list[ClusterCut]:
    """For each cluster of foreground returns: whether its first and its last end were cut
    off by background subtraction - the next beam beyond that end returned from the same
    surface (within ``gap_m``) but that return was dropped as map (a body beside a shelf) -
    and the returns of the beams past a cut end, as far as a body ``reach_m`` wide spans."""
    by_beam = np.full(beams, -1)
    by_beam[returns.beams] = np.arange(len(returns.beams))
    fg_index = np.flatnonzero(returns.foreground)

    def cut(end: int, step: int) -> bool:
        i = int(fg_index[end])
        j = int(by_beam[(int(returns.beams[i]) + step) % beams])
        if j < 0 or returns.foreground[j]:
            return False
        return bool(np.hypot(*(returns.points[j] - returns.points[i])) <= gap_m)

    def beyond(end: int, step: int, sensor_range_m: float) -> np.ndarray:
        start = int(returns.beams[int(fg_index[end])])
        count = math.ceil(reach_m / max(sensor_range_m, 1e-3) / (2 * math.pi / beams)) + 1
        js = by_beam[(start + step * np.arange(1, count + 1)) % beams]
        return returns.points[js[js >= 0]]

    out = []
    for g in groups:
        first, last = cut(int(g[0]), -1), cut(int(g[-1]), 1)
        if first == last:
            out.append(ClusterCut(first, last, _NOT_CUT.beyond))
            continue
        end, step = (int(g[0]), -1) if first else (int(g[-1]), 1)
        rng = float(returns.ranges[int(fg_index[end])])
        out.append(ClusterCut(first, last, beyond(end, step, rng)))
    return out


def cluster_points(
    points: np.ndarray,
    beam_index: np.ndarray,
    beams: int,
    gap_m: float,
    ranges_m: np.ndarray | None = None,
) -> list[np.ndarray]:
    """Split beam-ordered points where neighbours are further than ``gap_m`` apart.

    Returns index arrays into ``points``. Where beams between two neighbours returned
    nothing (dropouts), the allowed gap grows by the arc those beams span at that range.
    The scan is a circle: the last and the first cluster join when they touch across it.
    """
    n = len(points)
    if n == 0:
        return []
    step = np.hypot(*(np.diff(points, axis=0).T)) if n > 1 else np.zeros(0)
    allowed = np.full(len(step), gap_m)
    if ranges_m is not None and n > 1:
        missing = np.diff(beam_index) - 1
        arc = 2.0 * math.pi / beams * np.minimum(ranges_m[:-1], ranges_m[1:])
        allowed += np.minimum(np.maximum(missing, 0), 4) * arc
    cuts = np.flatnonzero(step > allowed) + 1
    groups = np.split(np.arange(n), cuts)
    if len(groups) > 1:
        first, last = groups[0], groups[-1]
        seam = float(np.hypot(*(points[first[0]] - points[last[-1]])))
        wraps = beam_index[first[0]] + beams - beam_index[last[-1]] <= 3
        if seam <= gap_m and wraps:
            groups = [np.concatenate((last, first)), *groups[1:-1]]
    return groups


def detect_people(
    points: np.ndarray,
    groups: list[np.ndarray],
    sensor: Pose,
    params: PerceptionParams,
    *,
    cut: list[ClusterCut] | None = None,
    beam_rad: float | None = None,
    field: LikelihoodField | None = None,
) -> list[PersonDetection]:
    """Human-size clusters, each with its body centre estimated from the visible arc.

    ``cut`` (from :func:`_cut_ends`): which ends of each cluster background subtraction cut
    off; a cluster cut at one end is placed by its uncut end and the body's size
    (:mod:`.body_fit`), not by its centroid, which the cut pulls off the shelf.
    ``beam_rad``: the scan's angle between beams (default: ``lidar_beams`` over a turn);
    ``field``: the map, where a cut-off body cannot stand.
    """
    a = params.scan_person_breadth_m / 2
    b = params.scan_person_depth_m / 2
    if beam_rad is None:
        beam_rad = 2 * math.pi / params.lidar_beams
    out = []
    for k, g in enumerate(groups):
        pts = points[g]
        centroid = pts.mean(axis=0)
        dx, dy = centroid[0] - sensor.x_m, centroid[1] - sensor.y_m
        rng = math.hypot(dx, dy)
        if rng < 1e-6:
            continue
        ux, uy = dx / rng, dy / rng
        across = (pts[:, 0] - centroid[0]) * -uy + (pts[:, 1] - centroid[1]) * ux
        width = float(across.max() - across.min()) if len(pts) > 1 else 0.0
        min_points = params.scan_person_min_points if rng <= 10.0 else 2
        if len(pts) < min_points:
            continue
        if not (params.scan_person_min_width_m <= width <= params.scan_person_max_width_m):
            continue
        ends = cut[k] if cut is not None else _NOT_CUT
        if ends.first != ends.last:
            x, y = centre_from_uncut_end(
                pts,
                (sensor.x_m, sensor.y_m),
                uncut_is_first=ends.last,
                beyond_cut=ends.beyond,
                beam_rad=beam_rad,
                a=a,
                b=b,
                in_obstacle=None if field is None else field.blocked_at,
            )
            out.append(PersonDetection(x, y, width, len(pts)))
            continue
        # The returns cover the body's width less about one beam spacing.
        half_across = min(max(width / 2 + rng * math.radians(0.25), b), a)
        # Mean depth of the near side of the ellipse behind its centre, the returns spread
        # evenly across it: the near side at an across offset u is the half chord there,
        # c sqrt(1 - (u / h)^2), whose mean is pi/4 c; c, the half chord along the line of
        # sight through the centre, is a b / h for an ellipse of semi-axes a, b and half
        # width h seen across it. (The support sqrt(a^2 + b^2 - h^2), used before, is the
        # body's extent along the line of sight, not this chord: 2 cm too deep at 40-60
        # degrees, which the tracker read as the person speeding up and slowing down.)
        push = math.pi / 4 * a * b / half_across
        out.append(
            PersonDetection(
                float(centroid[0] + push * ux), float(centroid[1] + push * uy), width, len(pts)
            )
        )
    return out


def detect_in_scan(
    scan: LaserScan, sensor: Pose, field: LikelihoodField, params: PerceptionParams
) -> list[PersonDetection]:
    """The people of one scan taken from ``sensor`` (world pose): subtract the map, cluster,
    detect (a cluster the map's margin cut off placed by its uncut end)."""
    returns = _scan_returns(scan, sensor, field, params)
    pts = returns.points[returns.foreground]
    beam_idx = returns.beams[returns.foreground]
    beams, gap_m = len(scan.ranges_m), params.scan_cluster_gap_m
    groups = cluster_points(pts, beam_idx, beams, gap_m, scan.ranges_m[beam_idx])
    return detect_people(
        pts,
        groups,
        sensor,
        params,
        cut=_cut_ends(returns, groups, beams, gap_m, params.scan_person_breadth_m),
        beam_rad=scan.angle_increment_rad,
        field=field,
    )


_RECEDING_NEAR_M = 2.0
_RECEDING_SPEED_MPS = 0.2


def _inside_obstacle(field: LikelihoodField, track: _Track) -> bool:
    x, y = np.array([track.x[0]]), np.array([track.x[1]])
    flat, inside = field._flat_index(x, y)
    return bool(not inside[0] or not field.free.ravel()[flat[0]])


def _receding(track: _Track, sensor: Pose) -> bool:
    dx, dy = track.x[0] - sensor.x_m, track.x[1] - sensor.y_m
    d = math.hypot(dx, dy)
    if d < _RECEDING_NEAR_M:
        return False
    opening = (dx * track.x[2] + dy * track.x[3]) / d
    return bool(opening > _RECEDING_SPEED_MPS)


class ScanPeopleTracker:
    """Constant-velocity Kalman tracks of the people in successive scans."""

    def __init__(self, *, params: PerceptionParams, range_m: float = 20.0) -> None:
        self.params = params
        self.range_m = range_m
        self._tracks: list[_Track] = []
        self._next_id = 1
        self._dropped_at_s: float | None = None
        self._t_s: float | None = None
        self.last_detections: list[PersonDetection] = []
        self._transitions: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    @property
    def tracking_lost(self) -> bool:
        """A person the tracker followed is coasting (> 0.3 s unseen) or was dropped.

        After a drop the symptom holds until a new track is confirmed, for at most another
        ``scan_tracker_max_coast_s`` (someone who left for good is not "lost" for ever).
        A person walking away from the robot more than ``_RECEDING_NEAR_M`` from it (past it,
        leaving the aisle) may disappear without this being a symptom.
        """
        if self._t_s is None:
            return False
        coasting = any(
            t.confirmed and not t.receding and self._t_s - t.last_seen_s > 0.3 + 1e-9
            for t in self._tracks
        )
        dropped = (
            self._dropped_at_s is not None
            and self._t_s - self._dropped_at_s <= self.params.scan_tracker_max_coast_s + 1e-9
        )
        return coasting or dropped

    def reset(self) -> None:
        """Forget every track (a new task)."""
        self._tracks = []
        self._dropped_at_s = None
        self._t_s = None

    def _predict(self, track: _Track, dt: float) -> None:
        f, noise = self._transition(dt)
        track.x = f @ track.x
        track.p = f @ track.p @ f.T + noise

    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The constant-velocity model's transition and noise over ``dt`` (kept per dt: the
        scans come at one rate)."""
        cached = self._transitions.get(dt)
        if cached is None:
            f = np.eye(4)
            f[0, 2] = f[1, 3] = dt
            q = self.params.scan_tracker_accel_noise_mps2**2
            # white-acceleration noise of the constant-velocity model, per axis
            q11, q12, q22 = q * dt**4 / 4, q * dt**3 / 2, q * dt * dt
            noise = np.array(
                [[q11, 0, q12, 0], [0, q11, 0, q12], [q12, 0, q22, 0], [0, q12, 0, q22]]
            )
            if len(self._transitions) > 64:
                self._transitions.clear()
            cached = self._transitions[dt] = (f, noise)
        return cached

    def update(
        self,
        *,
        scan: LaserScan,
        sensor: Pose,
        field: LikelihoodField,
        t_s: float | None = None,
        suppress: bool = False,
    ) -> list[PersonEstimate]:
        """Process one scan taken from ``sensor`` (world pose) and report the tracks.

        Tracks are predicted to the scan's time, updated with its detections and reported
        predicted to ``t_s`` (default: the scan's time; later when the scan arrived late).
        ``suppress`` drops the scan's detections (an injected tracking dropout).
        """
        detections = [] if suppress else detect_in_scan(scan, sensor, field, self.params)
        self.last_detections = detections
        return self.step(
            detections=detections, scan_t_s=scan.t_s, sensor=sensor, t_s=t_s, field=field
        )

    def step(
        self,
        *,
        detections: list[PersonDetection],
        scan_t_s: float,
        sensor: Pose,
        t_s: float | None = None,
        field: LikelihoodField | None = None,
    ) -> list[PersonEstimate]:
        """Advance the tracks to ``scan_t_s`` and associate ``detections`` with them.

        With the map's ``field``, a track coasting into a wall or shelf is dropped (nobody
        walks through one: they left where the LiDAR cannot see).
        """
        p = self.params
        if self._t_s is not None and scan_t_s > self._t_s:
            for track in self._tracks:
                self._predict(track, scan_t_s - self._t_s)
        if self._t_s is None or scan_t_s > self._t_s:
            self._t_s = scan_t_s
        now = self._t_s
        r = p.scan_tracker_measurement_std_m**2
        unused = set(range(len(detections)))
        if self._tracks and detections:
            cost = np.full((len(self._tracks), len(detections)), np.inf)
            min_gate2 = p.scan_tracker_min_gate_m**2
            for i, track in enumerate(self._tracks):
                # innovation covariance S = P_xy + R, inverted in closed form (2 x 2)
                sa = float(track.p[0, 0]) + r
                sb = float(track.p[0, 1])
                sd = float(track.p[1, 1]) + r
                det_s = sa * sd - sb * sb
                tx, ty = float(track.x[0]), float(track.x[1])
                for j, det in enumerate(detections):
                    ix, iy = det.x_m - tx, det.y_m - ty
                    if ix * ix + iy * iy > p.scan_tracker_max_gate_m**2:
                        continue
                    d2 = (sd * ix * ix - 2 * sb * ix * iy + sa * iy * iy) / det_s
                    # the statistical gate, but never narrower than a body: a person who
                    # stops short is still the same person
                    if d2 <= p.scan_tracker_gate or ix * ix + iy * iy <= min_gate2:
                        cost[i, j] = d2
            finite = np.isfinite(cost)
            if finite.any():
                big = 1e6
                if cost.size == 1:  # one track, one detection: nothing to assign
                    rows, cols = np.zeros(1, np.intp), np.zeros(1, np.intp)
                else:
                    rows, cols = linear_sum_assignment(np.where(finite, cost, big))
                for ti, dj in zip(rows.tolist(), cols.tolist(), strict=True):
                    if not finite[ti, dj]:
                        continue
                    self._correct(self._tracks[ti], detections[dj], r, now)
                    unused.discard(dj)
        for track in self._tracks:
            if track.last_seen_s == now:  # judged while seen, kept while coasting
                track.receding = _receding(track, sensor)
        kept = []
        for track in self._tracks:
            unseen = now - track.last_seen_s
            if unseen > 0 and field is not None and _inside_obstacle(field, track):
                if track.confirmed and not track.receding:
                    self._dropped_at_s = now
                continue
            limit = (
                p.scan_tracker_max_coast_s if track.confirmed else p.scan_tracker_tentative_coast_s
            )
            if unseen > limit + 1e-9:
                if track.confirmed and not track.receding:
                    self._dropped_at_s = now
                continue
            kept.append(track)
        self._tracks = kept
        for j in sorted(unused):
            det = detections[j]
            self._tracks.append(
                _Track(
                    track_id=self._next_id,
                    x=np.array([det.x_m, det.y_m, 0.0, 0.0]),
                    p=np.diag([r, r, 1.0, 1.0]),
                    last_seen_s=now,
                    confirmed=p.scan_tracker_confirm_hits <= 1,
                )
            )
            self._next_id += 1
        return self.report(sensor=sensor, t_s=t_s)

    def _correct(self, track: _Track, det: PersonDetection, r: float, now: float) -> None:
        dt = now - track.last_seen_s
        if track.hits == 1 and dt > 1e-6:
            # two-point initialisation: the velocity from the first two detections, rather
            # than a filter that starts at rest and needs a second to catch up
            vx = (det.x_m - track.x[0] + track.x[2] * dt) / dt
            vy = (det.y_m - track.x[1] + track.x[3] * dt) / dt
            var_v = 2 * r / (dt * dt)
            track.x = np.array([det.x_m, det.y_m, vx, vy])
            track.p = np.diag([r, r, var_v, var_v])
            track.p[0, 2] = track.p[2, 0] = track.p[1, 3] = track.p[3, 1] = r / dt
            track.hits += 1
            track.last_seen_s = now
            if track.hits >= self.params.scan_tracker_confirm_hits:
                track.confirmed = True
                self._dropped_at_s = None
            return
        h = np.zeros((2, 4))
        h[0, 0] = h[1, 1] = 1.0
        # the innovation covariance S = P_xy + R and its inverse in closed form (2 x 2)
        sa, sb = track.p[0, 0] + r, track.p[0, 1]
        sc, sd = track.p[1, 0], track.p[1, 1] + r
        s_inv = np.array([[sd, -sb], [-sc, sa]]) / (sa * sd - sb * sc)
        k = track.p[:, :2] @ s_inv
        innov = np.array([det.x_m - track.x[0], det.y_m - track.x[1]])
        track.x = track.x + k @ innov
        track.p = (np.eye(4) - k @ h) @ track.p
        track.p = (track.p + track.p.T) / 2
        track.hits += 1
        track.last_seen_s = now
        if not track.confirmed and track.hits >= self.params.scan_tracker_confirm_hits:
            track.confirmed = True
            self._dropped_at_s = None

    def report(self, *, sensor: Pose, t_s: float | None = None) -> list[PersonEstimate]:
        """Confirmed tracks within range, predicted to ``t_s``."""
        now = self._t_s if self._t_s is not None else 0.0
        ahead = 0.0 if t_s is None else max(0.0, t_s - now)
        out = []
        for t in self._tracks:
            if not t.confirmed:
                continue
            x = t.x[0] + t.x[2] * ahead
            y = t.x[1] + t.x[3] * ahead
            if math.hypot(x - sensor.x_m, y - sensor.y_m) > self.range_m:
                continue
            out.append(
                PersonEstimate(
                    track_id=t.track_id,
                    x_m=float(x),
                    y_m=float(y),
                    vx_mps=float(t.x[2]),
                    vy_mps=float(t.x[3]),
                    position_std_m=math.sqrt(max(0.0, (t.p[0, 0] + t.p[1, 1]) / 2)),
                    time_since_detection_s=round(now - t.last_seen_s + ahead, 6),
                )
            )
        return out

    def covariance(self, track_id: int) -> np.ndarray | None:
        """The 4 x 4 state covariance ([x, y, vx, vy]) of a track, if it exists."""
        for t in self._tracks:
            if t.track_id == track_id:
                return t.p.copy()
        return None
