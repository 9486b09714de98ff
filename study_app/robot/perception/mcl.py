"""Monte Carlo localisation on a planar scan and odometry (AMCL-style; paper Sec. 4.4).

The paper's robot localised "with a particle-filter-based method on the LiDAR and odometry
inputs [...] map-matching using an end point model [...] at 10 Hz". This is that filter, in
the form of Thrun, Burgard & Fox, *Probabilistic Robotics* (Ch. 4, 5, 6, 8) and ROS AMCL:

- **motion model** for an omni-directional base: each particle moves by the odometry
  increment (forward, sideways, turn in its own frame) plus Gaussian noise whose size grows
  with the distance driven and the angle turned (``mcl_alpha_*``), with a small floor that
  keeps the set diverse while the robot stands;
- **likelihood-field sensor model** (:mod:`.likelihood_field`): an evenly subsampled set of
  ``mcl_beams`` end points per scan, each scored by its distance to the map, tempered by
  ``mcl_beam_weight`` because neighbouring beams are not independent;
- **low-variance (systematic) resampling** when the effective sample size falls below
  ``mcl_resample_threshold``, with a **KLD-adaptive** particle count (Fox 2003) between
  ``mcl_particles`` and ``mcl_max_particles`` (or a fixed ``mcl_particles``);
- **global initialisation** over the free space: ``mcl_global_candidates`` random poses are
  scored on the scan and the best kept as the particle set (sensor resetting, Lenser &
  Veloso 2000); the same **recovery** runs when the scan has not fitted the map at the
  estimate for ``mcl_lost_after_s``.

The estimate is the weighted mean of the particles around the heaviest one (not of all: a
set still split between two places would average to a wall between them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from study_app.robot.geometry import wrap_angle
from study_app.robot.params import PerceptionParams
from study_app.robot.perception.likelihood_field import LikelihoodField, clamp
from study_app.robot.perception.scan import LaserScan, OdometryDelta, SensorMount
from study_app.robot.types import Pose

# Standard normal quantile of the KLD bound's confidence (1 - delta = 0.99).
_KLD_Z = 2.326
# Beams used to score global candidates (coarse: many poses, cheap).
_GLOBAL_BEAMS = 36
_GLOBAL_SIGMA_M = 0.12
_MODE_RADIUS_M = 0.5
_MODE_ANGLE_RAD = math.radians(20.0)
_CONVERGED_STD_M = 0.1
_ROUGHEN_M = 0.02
_ROUGHEN_RAD = math.radians(1.0)
_UNCERTAIN_BEAM_FACTOR = 4
_FIRST_LOOK_TEMPER = 0.2
_LOCAL_SEARCH_M = 0.4
_LOCAL_SEARCH_RAD = math.radians(15.0)
# log-weight taken from a particle inside an obstacle (after tempering)
_OCCUPIED_PENALTY = 10.0


@dataclass(frozen=True, slots=True)
class LocalisationEstimate:
    """The filter's belief after one update.

    ``std_xy_m`` and ``std_theta_rad`` are the spread of the whole particle set (large while
    it is split); ``fit`` is the share of the used beams that end within 3 sigma of the map
    at ``pose``; ``converged`` means one tight cloud that fits.
    """

    pose: Pose
    std_xy_m: float
    std_theta_rad: float
    fit: float
    particles: int
    converged: bool
    relocalised: bool = False


class MonteCarloLocalisation:
    """A particle filter over (x, y, theta) against a :class:`LikelihoodField`.

    Parameters
    ----------
    field
        The map's likelihood field.
    params
        The ``mcl_*`` numbers (:class:`~study_app.robot.params.PerceptionParams`).
    mount
        The LiDAR's place on the robot.
    rng
        The filter's own generator (deterministic for a seed).
    clearance_m
        Global initialisation puts the robot's centre at least this far from obstacles (its
        footprint radius, a little less to allow for map error).
    """

    def __init__(
        self,
        *,
        field: LikelihoodField,
        params: PerceptionParams,
        mount: SensorMount | None = None,
        rng: np.random.Generator,
        clearance_m: float = 0.2,
    ) -> None:
        self.field = field
        self.params = params
        self.mount = mount or SensorMount()
        self.rng = rng
        self.clearance_m = clearance_m
        self._table = field.log_likelihood_table(
            sigma_m=params.mcl_sigma_hit_m, z_hit=params.mcl_z_hit
        )
        self._coarse_table = field.log_likelihood_table(
            sigma_m=max(_GLOBAL_SIGMA_M, params.mcl_sigma_hit_m), z_hit=params.mcl_z_hit
        )
        self._free_xy: np.ndarray | None = None
        self.particles = np.zeros((0, 3))
        self.weights = np.zeros(0)
        self._global_pending = False
        self._bad_fit_s = 0.0
        self._recoveries = 0
        self._last_t_s: float | None = None
        self.estimate: LocalisationEstimate | None = None

    # ------------------------------------------------------------------ initialisation
    def set_pose(
        self, pose: Pose, *, std_xy_m: float = 0.02, std_theta_rad: float = math.radians(1.0)
    ) -> None:
        """Start from a known pose (a Gaussian cloud of ``mcl_particles`` around it)."""
        n = self.params.mcl_particles
        p = np.empty((n, 3))
        p[:, 0] = pose.x_m + self.rng.normal(0.0, std_xy_m, n)
        p[:, 1] = pose.y_m + self.rng.normal(0.0, std_xy_m, n)
        p[:, 2] = pose.theta_rad + self.rng.normal(0.0, std_theta_rad, n)
        self.particles = p
        self.weights = np.full(n, 1.0 / n)
        self._global_pending = False
        self._bad_fit_s = 0.0
        self.estimate = LocalisationEstimate(pose, std_xy_m, std_theta_rad, 1.0, n, True)

    def set_unknown(self) -> None:
        """Forget the pose: particles uniform over the free space (the next scan localises)."""
        n = max(self.params.mcl_max_particles, self.params.mcl_particles)
        self.particles = self._uniform_poses(n)
        self.weights = np.full(n, 1.0 / n)
        self._global_pending = True
        self._bad_fit_s = 0.0
        self.estimate = None

    def _uniform_poses(self, n: int) -> np.ndarray:
        if self._free_xy is None:
            self._free_xy = self.field.free_cells_xy(self.clearance_m)
            if len(self._free_xy) == 0:
                raise ValueError("the map has no free space to put the robot in")
        cells = self._free_xy[self.rng.integers(0, len(self._free_xy), n)]
        half = self.field.resolution_m / 2
        out = np.empty((n, 3))
        out[:, :2] = cells + self.rng.uniform(-half, half, (n, 2))
        out[:, 2] = self.rng.uniform(-math.pi, math.pi, n)
        return out

    # ------------------------------------------------------------------ the filter
    def predict(self, odom: OdometryDelta) -> None:
        """Move every particle by the odometry increment, with noise (omni motion model)."""
        p = self.params
        n = len(self.particles)
        trans = odom.translation_m
        rot = abs(odom.dtheta_rad)
        sigma_t = p.mcl_alpha_translation * trans + p.mcl_min_noise_m
        sigma_r = (
            p.mcl_alpha_rotation * rot
            + p.mcl_alpha_rotation_per_m * trans
            + math.radians(p.mcl_min_noise_deg)
        )
        noise = self.rng.normal(0.0, 1.0, (n, 3))
        dx = odom.dx_m + sigma_t * noise[:, 0]
        dy = odom.dy_m + sigma_t * noise[:, 1]
        th = self.particles[:, 2]
        c, s = np.cos(th), np.sin(th)
        self.particles[:, 0] += c * dx - s * dy
        self.particles[:, 1] += s * dx + c * dy
        self.particles[:, 2] = th + odom.dtheta_rad + sigma_r * noise[:, 2]

    def _beam_end_points(self, scan: LaserScan, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Up to ``count`` evenly spread valid end points, in the robot's body frame."""
        x, y, _ = scan.points_sensor()
        if len(x) > count:
            # an even stride from a random first beam: over a few scans every beam counts,
            # so a small feature between the strides is not missed for good
            stride = len(x) / count
            pick = (self.rng.uniform(0.0, stride) + stride * np.arange(count)).astype(np.intp)
            x, y = x[pick], y[pick]
        m = self.mount
        c, s = math.cos(m.yaw_rad), math.sin(m.yaw_rad)
        return m.x_m + c * x - s * y, m.y_m + s * x + c * y

    def _log_likelihood(
        self, poses: np.ndarray, bx: np.ndarray, by: np.ndarray, table: np.ndarray
    ) -> np.ndarray:
        """Sum over beams of log p(end point | pose), for each pose (rows of ``poses``)."""
        f = self.field
        rows, cols = f.shape
        inv = 1.0 / f.resolution_m
        # in grid cells and single precision: this is the filter's inner loop
        th = poses[:, 2]
        c = np.cos(th).astype(np.float32)[:, None]
        s = np.sin(th).astype(np.float32)[:, None]
        bxs = (bx * inv).astype(np.float32)
        bys = (by * inv).astype(np.float32)
        px = ((poses[:, 0] - f.origin_x_m) * inv).astype(np.float32)[:, None]
        py = ((poses[:, 1] - f.origin_y_m) * inv).astype(np.float32)[:, None]
        gx = c * bxs
        gx -= s * bys
        gx += px
        gy = s * bxs
        gy += c * bys
        gy += py
        # end points beyond the grid land on its border ring, which scores as "outside"
        ci = gx.astype(np.int32)
        clamp(ci, cols - 1)
        ri = gy.astype(np.int32)
        clamp(ri, rows - 1)
        ri *= cols
        ri += ci
        return table.take(ri).sum(axis=1, dtype=np.float64)

    def _global_candidates(self, bx: np.ndarray, by: np.ndarray, keep: int) -> np.ndarray:
        """The ``keep`` best of ``mcl_global_candidates`` random free-space poses."""
        if len(bx) > _GLOBAL_BEAMS:
            pick = np.linspace(0, len(bx) - 1, _GLOBAL_BEAMS).round().astype(np.intp)
            cbx, cby = bx[pick], by[pick]
        else:
            cbx, cby = bx, by
        total = max(self.params.mcl_global_candidates, keep)
        poses = self._uniform_poses(total)
        scores = np.empty(total)
        chunk = 8192
        for start in range(0, total, chunk):
            part = poses[start : start + chunk]
            scores[start : start + chunk] = self._log_likelihood(part, cbx, cby, self._coarse_table)
        best = np.argpartition(-scores, keep - 1)[:keep]
        return poses[best]

    def _local_candidates(
        self, bx: np.ndarray, by: np.ndarray, around: Pose, keep: int
    ) -> np.ndarray:
        """The ``keep`` best of random poses near ``around`` (sigma 0.4 m, 15 degrees)."""
        total = max(self.params.mcl_global_candidates // 4, keep)
        poses = np.empty((total, 3))
        poses[:, 0] = around.x_m + self.rng.normal(0.0, _LOCAL_SEARCH_M, total)
        poses[:, 1] = around.y_m + self.rng.normal(0.0, _LOCAL_SEARCH_M, total)
        poses[:, 2] = around.theta_rad + self.rng.normal(0.0, _LOCAL_SEARCH_RAD, total)
        scores = self._log_likelihood(poses, bx, by, self._coarse_table)
        scores[~self._in_free_space(poses)] = -np.inf
        best = np.argpartition(-scores, keep - 1)[:keep]
        return poses[best]

    def _in_free_space(self, poses: np.ndarray) -> np.ndarray:
        f = self.field
        rows, cols = f.shape
        c = clamp(((poses[:, 0] - f.origin_x_m) / f.resolution_m).astype(np.intp), cols - 1)
        r = clamp(((poses[:, 1] - f.origin_y_m) / f.resolution_m).astype(np.intp), rows - 1)
        return f.free[r, c]

    def _fit(self, pose: Pose, bx: np.ndarray, by: np.ndarray) -> float:
        if len(bx) == 0:
            return 0.0
        if not self._in_free_space(np.array([[pose.x_m, pose.y_m, pose.theta_rad]]))[0]:
            return 0.0  # inside a shelf: whatever the beams say, this is not where it is
        c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
        d = self.field.distance_at(pose.x_m + c * bx - s * by, pose.y_m + s * bx + c * by)
        return float(np.mean(d < 3.0 * self.params.mcl_sigma_hit_m))

    def _mode_estimate(self) -> tuple[Pose, float, float]:
        p, w = self.particles, self.weights
        best = p[int(np.argmax(w))]
        cos_t, sin_t = np.cos(p[:, 2]), np.sin(p[:, 2])
        dx, dy = p[:, 0] - best[0], p[:, 1] - best[1]
        # same heading within the mode's angle: cos of the difference above its cosine
        cos_diff = cos_t * math.cos(best[2]) + sin_t * math.sin(best[2])
        near = (dx * dx + dy * dy < _MODE_RADIUS_M**2) & (cos_diff > math.cos(_MODE_ANGLE_RAD))
        wn = w[near]
        wn = wn / wn.sum()
        x = float(wn @ p[near, 0])
        y = float(wn @ p[near, 1])
        th = math.atan2(float(wn @ sin_t[near]), float(wn @ cos_t[near]))
        mx = float(w @ p[:, 0])
        my = float(w @ p[:, 1])
        std_xy = math.sqrt(max(0.0, float(w @ ((p[:, 0] - mx) ** 2 + (p[:, 1] - my) ** 2)) / 2))
        resultant = math.hypot(float(w @ cos_t), float(w @ sin_t))
        std_th = math.sqrt(max(0.0, -2.0 * math.log(max(resultant, 1e-12))))
        return Pose(x, y, wrap_angle(th)), std_xy, std_th

    def _resample(self, *, uncertain: bool = False) -> None:
        p = self.params
        w = self.weights
        n_now = len(w)
        ceiling = max(p.mcl_max_particles, p.mcl_particles)
        # while the pose is uncertain, keep enough particles that a place which is
        # behind now (it may be the right one) is not lost to resampling noise
        floor = max(p.mcl_particles, p.mcl_max_particles // 4) if uncertain else p.mcl_particles
        # KLD draws from a shuffled systematic sample and keeps the prefix the bound asks
        # for; a tight cloud needs few, so try a small draw before the full one
        draws = (min(ceiling, 2 * max(floor, n_now)), ceiling) if p.mcl_kld else (p.mcl_particles,)
        for m in draws:
            positions = (self.rng.uniform() + np.arange(m)) / m
            idx = np.searchsorted(np.cumsum(w), positions)
            clamp(idx, n_now - 1)
            new = self.particles[idx]
            if not p.mcl_kld:
                break
            new = new[self.rng.permutation(m)]
            n = self._kld_count(new, floor)
            if n < m or m == ceiling:
                new = new[:n]
                break
        self.particles = new.copy()
        self.weights = np.full(len(new), 1.0 / len(new))

    def _kld_count(self, particles: np.ndarray, floor: int) -> int:
        """Fewest particles (prefix of a shuffled set) meeting the KLD bound (Fox 2003)."""
        p = self.params
        bins = np.floor(particles[:, 0] / p.mcl_kld_bin_m).astype(np.int64) * 1_000_003
        bins += np.floor(particles[:, 1] / p.mcl_kld_bin_m).astype(np.int64) * 1_009
        bins += np.floor(wrap_angles(particles[:, 2]) / math.radians(p.mcl_kld_bin_deg)).astype(
            np.int64
        )
        _, first = np.unique(bins, return_index=True)
        first.sort()
        m = len(particles)
        n = np.arange(1, m + 1)
        k = np.searchsorted(first, n, side="left").astype(float)  # bins among the first n
        k1 = np.maximum(k - 1.0, 1.0)
        a = 2.0 / (9.0 * k1)
        bound = k1 / (2.0 * p.mcl_kld_error) * (1.0 - a + np.sqrt(a) * _KLD_Z) ** 3
        ok = np.flatnonzero((n >= bound) & (n >= floor))
        return int(ok[0]) + 1 if len(ok) else m

    def update(
        self,
        *,
        scan: LaserScan | None,
        odom: OdometryDelta,
        scan_offset: OdometryDelta | None = None,
    ) -> LocalisationEstimate:
        """One filter step: motion, then (with a scan) weighting, estimate, resampling.

        ``scan=None`` (no new scan this tick) only moves the particles. ``scan_offset`` is
        the odometry from now back to the time the scan was taken (a late scan): each
        particle is scored where it was then.
        """
        if len(self.particles) == 0:
            raise ValueError("the filter has no particles: call set_pose or set_unknown first")
        self.predict(odom)
        dt = 0.0
        if scan is not None:
            dt = 0.0 if self._last_t_s is None else max(0.0, scan.t_s - self._last_t_s)
            self._last_t_s = scan.t_s
        if scan is None:
            return self._moved_estimate(odom)
        last = self.estimate
        sharp = not self._global_pending and last is not None and last.converged
        # While the pose is uncertain, use more beams: telling two similar places apart
        # may rest on a few beams (a pillar), and the lost phase is short.
        beams = self.params.mcl_beams * (1 if sharp else _UNCERTAIN_BEAM_FACTOR)
        bx, by = self._beam_end_points(scan, beams)
        if len(bx) < 4:  # nothing to match against (a blind scan): dead reckoning
            return self._moved_estimate(odom)
        if scan_offset is not None:
            # a late scan: end points as seen from where the robot was when it was taken
            m = scan_offset
            bx, by = (
                m.dx_m + math.cos(m.dtheta_rad) * bx - math.sin(m.dtheta_rad) * by,
                (m.dy_m + math.sin(m.dtheta_rad) * bx + math.cos(m.dtheta_rad) * by),
            )
        relocalised = False
        if self._global_pending:
            keep = max(self.params.mcl_max_particles, self.params.mcl_particles)
            self.particles = self._global_candidates(bx, by, keep)
            self.weights = np.full(keep, 1.0 / keep)
            self._global_pending = False
            relocalised = True
        elif self._bad_fit_s >= self.params.mcl_lost_after_s and last is not None:
            # recovery: half the set restarts from the best candidates, first around the
            # estimate (wheel slip, a bump), then, if that did not fit either, anywhere
            n = len(self.particles)
            if self._recoveries == 0:
                fresh = self._local_candidates(bx, by, last.pose, n)
            else:
                fresh = self._global_candidates(bx, by, n)
            kept = self.rng.permutation(n)[: n // 2]
            self.particles = np.vstack((self.particles[kept], fresh[: n - len(kept)]))
            self.weights = np.full(n, 1.0 / n)
            self._bad_fit_s = 0.0
            self._recoveries += 1
            relocalised = True
        # Until one tight cloud remains, score with the wide (coarse) model: a sharp model
        # would let one lucky candidate take all the weight in the first update.
        sharp = sharp and not relocalised
        table = self._table if sharp else self._coarse_table
        loglik = self._log_likelihood(self.particles, bx, by, table)
        loglik *= self.params.mcl_beam_weight
        # a robot cannot stand inside a shelf or outside the store
        loglik[~self._in_free_space(self.particles)] -= _OCCUPIED_PENALTY
        if relocalised:
            # the first look at fresh candidates: their alignment is luck, so let it decide
            # little; later updates, after roughening, compare the places themselves
            loglik *= _FIRST_LOOK_TEMPER
        w = self.weights * np.exp(loglik - loglik.max())
        total = w.sum()
        self.weights = (
            w / total if total > 0 and np.isfinite(total) else np.full(len(w), 1 / len(w))
        )
        pose, std_xy, std_th = self._mode_estimate()
        fit = self._fit(pose, bx, by)
        if fit < self.params.mcl_lost_fit:
            self._bad_fit_s += dt
        else:
            self._bad_fit_s = 0.0
            self._recoveries = 0
        n_eff = 1.0 / float(np.sum(self.weights**2))
        converged = std_xy < _CONVERGED_STD_M and fit >= self.params.mcl_lost_fit
        if n_eff < self.params.mcl_resample_threshold * len(self.weights) or relocalised:
            self._resample(uncertain=not converged)
            if not converged:
                # roughening: while the pose is uncertain, copies of one candidate spread out
                # and search its neighbourhood instead of repeating its error
                n = len(self.particles)
                self.particles[:, :2] += self.rng.normal(0.0, _ROUGHEN_M, (n, 2))
                self.particles[:, 2] += self.rng.normal(0.0, _ROUGHEN_RAD, n)
        self.estimate = LocalisationEstimate(
            pose=pose,
            std_xy_m=std_xy,
            std_theta_rad=std_th,
            fit=fit,
            particles=len(self.particles),
            converged=converged,
            relocalised=relocalised,
        )
        return self.estimate

    def _moved_estimate(self, odom: OdometryDelta) -> LocalisationEstimate:
        last = self.estimate
        if last is None:
            pose, std_xy, std_th = self._mode_estimate()
            self.estimate = LocalisationEstimate(
                pose, std_xy, std_th, 0.0, len(self.particles), False
            )
            return self.estimate
        moved = LocalisationEstimate(
            pose=odom.apply(last.pose),
            std_xy_m=last.std_xy_m,
            std_theta_rad=last.std_theta_rad,
            fit=last.fit,
            particles=len(self.particles),
            converged=last.converged,
        )
        self.estimate = moved
        return moved


def wrap_angles(angles: np.ndarray) -> np.ndarray:
    """Wrap an array of angles to [-pi, pi)."""
    return (angles + np.pi) % (2.0 * np.pi) - np.pi
