"""People tracking (paper Sec. 4.4): noisy detections and a constant-velocity Kalman tracker.

The paper's pipeline (background subtraction, clustering of human-sized entities, particle
filter) is modelled by its output: each scan yields the person's position plus Gaussian noise
(the cluster centre), sometimes nothing (a miss, an occlusion, or an injected dropout). The
tracker keeps one constant-velocity Kalman filter per person, so a track survives short gaps
("even with occlusions [...] it can continuously track", Sec. 4.4) and gives the velocity the
planner needs for ``t_cross``.

Visible symptom: :attr:`PeopleTracker.tracking_lost` is true while a confirmed track coasts
without detections for more than ``lost_after_s``, and after a confirmed track was dropped
until a new one is confirmed - what a condition checker can see in real telemetry. Given the
sensor's position, only people near the robot count (``near_m``): someone walking out of the
scene at the far end of the store is not a person the robot lost (with several people, the
drop of whoever left latched the symptom for the rest of the task: 5-20 s of "lost" without
a fault).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from study_app.robot.types import PersonEstimate

_LEAVING_SPEED_MPS = 0.2  # walking away from the sensor faster than this: leaving


@dataclass(frozen=True, slots=True)
class Detection:
    """One human-sized cluster in a scan (world frame)."""

    x_m: float
    y_m: float


@dataclass
class _Track:
    track_id: int
    # state [x, y, vx, vy] and its 4 x 4 covariance, kept as plain lists of floats
    state: list[float]
    cov: list[list[float]]
    hits: int = 1
    since_update_s: float = 0.0
    confirmed: bool = False
    history: list[float] = field(default_factory=list)


class PeopleTracker:
    """Constant-velocity Kalman tracks from noisy detections.

    Parameters
    ----------
    measurement_std_m
        Standard deviation of a detection.
    accel_noise_mps2
        White-acceleration process noise of the constant-velocity model.
    max_coast_s
        A track without detections is dropped after this long.
    gate_m
        Association gate: a detection further than this from every track starts a new one.
    confirm_hits
        Detections needed before a track is reported.
    lost_after_s
        Coasting longer than this raises ``tracking_lost``.
    """

    def __init__(
        self,
        *,
        measurement_std_m: float,
        accel_noise_mps2: float,
        max_coast_s: float,
        gate_m: float,
        confirm_hits: int = 2,
        lost_after_s: float = 0.3,
        near_m: float = 3.0,
    ) -> None:
        self.measurement_var = max(measurement_std_m, 0.005) ** 2
        self.accel_var = accel_noise_mps2**2
        self.max_coast_s = max_coast_s
        self.gate_m = gate_m
        self.confirm_hits = confirm_hits
        self.lost_after_s = lost_after_s
        self.near_m = near_m
        self._sensor_xy: tuple[float, float] | None = None
        self._tracks: list[_Track] = []
        self._next_id = 1
        self._dropped_confirmed = False

    def _near(self, track: _Track) -> bool:
        if self._sensor_xy is None:
            return True
        sx, sy = self._sensor_xy
        return math.hypot(track.state[0] - sx, track.state[1] - sy) <= self.near_m

    def _leaving(self, track: _Track) -> bool:
        """Last seen walking away from the sensor: gone from the scene, not lost."""
        if self._sensor_xy is None:
            return False
        dx, dy = track.state[0] - self._sensor_xy[0], track.state[1] - self._sensor_xy[1]
        d = math.hypot(dx, dy)
        if d == 0.0:
            return False
        return (track.state[2] * dx + track.state[3] * dy) / d > _LEAVING_SPEED_MPS

    @property
    def tracking_lost(self) -> bool:
        """True while a person the tracker was following is coasting or was dropped."""
        if any(
            t.confirmed and t.since_update_s > self.lost_after_s and self._near(t)
            for t in self._tracks
        ):
            return True
        return self._dropped_confirmed

    def _predict(self, track: _Track, dt: float) -> None:
        x, y, vx, vy = track.state
        track.state = [x + vx * dt, y + vy * dt, vx, vy]
        p = track.cov
        # P = F P F^T + Q for the constant-velocity model, per axis (x with vx, y with vy)
        q = self.accel_var
        q11 = q * dt**4 / 4
        q12 = q * dt**3 / 2
        q22 = q * dt**2
        for i, j in ((0, 2), (1, 3)):
            pii, pij, pjj = p[i][i], p[i][j], p[j][j]
            new_ii = pii + 2 * dt * pij + dt * dt * pjj + q11
            new_ij = pij + dt * pjj + q12
            new_jj = pjj + q22
            p[i][i], p[i][j], p[j][i], p[j][j] = new_ii, new_ij, new_ij, new_jj
        track.since_update_s += dt

    def _update(self, track: _Track, det: Detection) -> None:
        p = track.cov
        r = self.measurement_var
        for i, j, z in ((0, 2, det.x_m), (1, 3, det.y_m)):
            pii, pij, pjj = p[i][i], p[i][j], p[j][j]
            s = pii + r
            k_i = pii / s
            k_j = pij / s
            innovation = z - track.state[i]
            track.state[i] += k_i * innovation
            track.state[j] += k_j * innovation
            p[i][i] = (1 - k_i) * pii
            p[i][j] = p[j][i] = (1 - k_i) * pij
            p[j][j] = pjj - k_j * pij
        track.hits += 1
        track.since_update_s = 0.0
        if track.hits >= self.confirm_hits:
            if not track.confirmed:
                self._dropped_confirmed = False
            track.confirmed = True

    def update(
        self,
        *,
        dt_s: float,
        detections: list[Detection],
        sensor_xy: tuple[float, float] | None = None,
    ) -> tuple[PersonEstimate, ...]:
        """Predict all tracks by ``dt_s``, associate the scan's detections, report tracks
        (``sensor_xy``: where the sensor is, so that only people near it count as lost)."""
        self._sensor_xy = sensor_xy
        for track in self._tracks:
            self._predict(track, dt_s)
        unused = list(detections)
        # greedy nearest-neighbour association, oldest tracks first
        for track in sorted(self._tracks, key=lambda t: t.track_id):
            best = None
            best_d = self.gate_m
            for det in unused:
                d = math.hypot(det.x_m - track.state[0], det.y_m - track.state[1])
                if d < best_d:
                    best, best_d = det, d
            if best is not None:
                self._update(track, best)
                unused.remove(best)
        kept = []
        for track in self._tracks:
            if track.since_update_s > self.max_coast_s:
                if track.confirmed and self._near(track) and not self._leaving(track):
                    self._dropped_confirmed = True
                continue
            kept.append(track)
        self._tracks = kept
        for det in unused:
            r = self.measurement_var
            self._tracks.append(
                _Track(
                    track_id=self._next_id,
                    state=[det.x_m, det.y_m, 0.0, 0.0],
                    cov=[
                        [r, 0.0, 0.0, 0.0],
                        [0.0, r, 0.0, 0.0],
                        [0.0, 0.0, 1.0, 0.0],
                        [0.0, 0.0, 0.0, 1.0],
                    ],
                    confirmed=self.confirm_hits <= 1,
                )
            )
            self._next_id += 1
        return tuple(
            PersonEstimate(
                track_id=t.track_id,
                x_m=t.state[0],
                y_m=t.state[1],
                vx_mps=t.state[2],
                vy_mps=t.state[3],
                position_std_m=math.sqrt(max(0.0, (t.cov[0][0] + t.cov[1][1]) / 2)),
                time_since_detection_s=t.since_update_s,
            )
            for t in self._tracks
            if t.confirmed
        )


def detect_people(
    *,
    people_xy: list[tuple[float, float]],
    sensor_xy: tuple[float, float],
    range_m: float,
    noise_std_m: float,
    miss_probability: float,
    rng: np.random.Generator,
) -> list[Detection]:
    """One simulated scan: each person within ``range_m`` seen with noise, or missed."""
    detections = []
    for px, py in people_xy:
        if math.hypot(px - sensor_xy[0], py - sensor_xy[1]) > range_m:
            continue
        if miss_probability > 0 and rng.random() < miss_probability:
            continue
        if noise_std_m > 0:
            nx, ny = rng.normal(0.0, noise_std_m, 2)
            detections.append(Detection(px + float(nx), py + float(ny)))
        else:
            detections.append(Detection(px, py))
    return detections
