"""Simulated LiDAR and wheel odometry, and the LiDAR pipeline run on them (perception "lidar").

- :class:`SimulatedLidar` ray-casts a 2D scan (``lidar_beams`` over 360 degrees, up to
  ``lidar_range_m``, Gaussian range noise) against the map's wall and shelf segments and every
  person's body ellipse, vectorised over beams x segments and beams x bodies. Occlusion is
  what ray casting gives: the nearest hit wins.
- :class:`WheelOdometry` reports the motion of each tick with an error that grows with it: a
  wheel-scale error drawn once per run, noise per metre driven and per radian turned, and a
  heading drift per metre.
- :class:`SimulatedLidarSensing` is what :class:`~study_app.robot.sim.simulator.StoreSimulation`
  asks each tick for the robot's pose estimate and the tracked people: it produces the scan
  and the odometry from ground truth, injects the LiDAR faults of
  :class:`~study_app.robot.perception.SensorFaults`, and feeds them to
  :class:`~study_app.robot.perception.LidarPerception` - the same object a real robot runs.

Faults (``--sensor-fault KIND[:LEVEL]``): beam dropout (each beam lost with a probability),
scan delay (scans reach the pipeline late), frozen scan (the driver repeats its last scan),
odometry slip (sideways motion reported that did not happen), occlusion (another shopper,
seen by the LiDAR only, stands between the robot and the person). The last three start when
the robot-person distance first falls under ``sensor_fault_at_distance_m``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from study_app.robot.params import RobotParams
from study_app.robot.perception.faults import SensorFaults
from study_app.robot.perception.lidar import LidarPerception, mount_from_params
from study_app.robot.perception.likelihood_field import LikelihoodField
from study_app.robot.perception.scan import LaserScan, OdometryDelta, SensorMount
from study_app.robot.types import PersonEstimate, PersonState, Pose, Twist
from study_app.robot.world import World

_SLIP_DURATION_S = 0.5
# the occluding shopper stands this far in front of the person, square to the line of sight
_OCCLUDER_AHEAD_M = 0.7
_OCCLUDER_BREADTH_M = 0.5
_OCCLUDER_DEPTH_M = 0.3


class SimulatedLidar:
    """A planar 360-degree LiDAR ray-cast against the map and people's body ellipses."""

    def __init__(
        self,
        *,
        world: World,
        beams: int,
        range_m: float,
        noise_m: float,
        mount: SensorMount,
        rng: np.random.Generator,
    ) -> None:
        self.world = world
        self.range_m = range_m
        self.noise_m = noise_m
        self.mount = mount
        self.rng = rng
        self.angle_increment_rad = 2.0 * math.pi / beams
        self.angle_min_rad = -math.pi
        self._angles = self.angle_min_rad + self.angle_increment_rad * np.arange(beams)
        segs = np.array([(s.x1_m, s.y1_m, s.x2_m, s.y2_m) for s in world.segments], dtype=float)
        self._p1 = segs[:, :2]
        self._e = segs[:, 2:] - segs[:, :2]

    def _cast(
        self, sensor: Pose, bodies: Sequence[tuple[float, float, float, float, float]]
    ) -> np.ndarray:
        """Exact ranges (inf = no return) of every beam."""
        ang = self._angles + sensor.theta_rad
        dx, dy = np.cos(ang), np.sin(ang)
        # rays o + t d against segments p1 + u e
        wx = self._p1[:, 0] - sensor.x_m
        wy = self._p1[:, 1] - sensor.y_m
        ex, ey = self._e[:, 0], self._e[:, 1]
        denom = np.multiply.outer(dx, ey)
        denom -= np.multiply.outer(dy, ex)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / denom  # parallel rays give inf/nan, which never count as hits
            t = (wx * ey - wy * ex) * inv
            u = np.multiply.outer(dy, wx)
            u -= np.multiply.outer(dx, wy)
            u *= inv
            u -= 0.5
            hit = (t > 1e-9) & (np.abs(u) <= 0.5 + 1e-9)
        ranges = np.where(hit, t, np.inf).min(axis=1)
        beams = len(self._angles)
        for cx, cy, angle, a, b in bodies:
            ox, oy = sensor.x_m - cx, sensor.y_m - cy
            # only the beams that can reach the body: within its angular radius
            dist = math.hypot(ox, oy)
            reach = max(a, b) + 0.01
            if dist > reach:
                half = math.asin(reach / dist)
                bearing = math.atan2(-oy, -ox) - sensor.theta_rad - self.angle_min_rad
                first = math.floor((bearing - half) / self.angle_increment_rad)
                count = math.ceil(2 * half / self.angle_increment_rad) + 2
                idx = np.arange(first, first + count) % beams
            else:
                idx = np.arange(beams)
            bdx, bdy = dx[idx], dy[idx]
            # the ray in the ellipse's frame, scaled so that the ellipse is the unit circle
            c, s = math.cos(angle), math.sin(angle)
            lox = (c * ox + s * oy) / a
            loy = (-s * ox + c * oy) / b
            ldx = (c * bdx + s * bdy) / a
            ldy = (-s * bdx + c * bdy) / b
            qa = ldx * ldx + ldy * ldy
            qb = 2.0 * (lox * ldx + loy * ldy)
            qc = lox * lox + loy * loy - 1.0
            disc = qb * qb - 4.0 * qa * qc
            with np.errstate(invalid="ignore"):
                root = np.sqrt(disc)
            t_body = (-qb - root) / (2.0 * qa)
            closer = (disc >= 0) & (t_body > 0) & (t_body < ranges[idx])
            ranges[idx[closer]] = t_body[closer]
        return ranges

    def scan(
        self,
        *,
        robot: Pose,
        people: Sequence[PersonState],
        t_s: float,
        dropout_probability: float = 0.0,
    ) -> LaserScan:
        """One scan from the robot's true pose; returns beyond the range are ``inf``."""
        sensor = self.mount.sensor_pose(robot)
        bodies = [
            (
                p.x_m,
                p.y_m,
                p.heading_rad + math.pi / 2 + p.shoulder_turn_rad,
                p.breadth_m / 2,
                p.depth_m / 2,
            )
            for p in people
        ]
        ranges = self._cast(sensor, bodies)
        if self.noise_m > 0:
            ranges = ranges + self.rng.normal(0.0, self.noise_m, ranges.shape)
        ranges[ranges > self.range_m] = np.inf
        if dropout_probability > 0:
            ranges[self.rng.random(ranges.shape) < dropout_probability] = np.inf
        return LaserScan(
            ranges_m=ranges,
            angle_min_rad=self.angle_min_rad,
            angle_increment_rad=self.angle_increment_rad,
            t_s=t_s,
            range_max_m=self.range_m,
        )


class WheelOdometry:
    """Wheel odometry whose error is proportional to the motion."""

    def __init__(
        self,
        *,
        translation_noise: float,
        rotation_noise: float,
        drift_rad_per_m: float,
        scale_error: float,
        rng: np.random.Generator,
    ) -> None:
        self.translation_noise = translation_noise
        self.rotation_noise = rotation_noise
        self.drift_rad_per_m = drift_rad_per_m
        self.rng = rng
        # a wheel-radius error: the same for the whole run
        self.scale = 1.0 + (float(rng.normal(0.0, scale_error)) if scale_error > 0 else 0.0)

    def measure(self, previous: Pose, current: Pose) -> OdometryDelta:
        """What the encoders report for the true motion from ``previous`` to ``current``."""
        true = OdometryDelta.between(previous, current)
        trans = true.translation_m
        rot = abs(true.dtheta_rad)
        n = self.rng.normal(0.0, 1.0, 3)
        sigma_t = self.translation_noise * trans
        sigma_r = self.rotation_noise * rot + self.drift_rad_per_m * trans
        return OdometryDelta(
            true.dx_m * self.scale + sigma_t * float(n[0]),
            true.dy_m * self.scale + sigma_t * float(n[1]),
            true.dtheta_rad + sigma_r * float(n[2]),
        )


@dataclass(frozen=True)
class PerceptionFrame:
    """What the pipeline saw at one tick, for animations: scan points and particles."""

    t_s: float
    scan_xy: np.ndarray  # (N, 2) world points placed with the *estimated* pose
    particles_xy: np.ndarray  # (M, 2) a subsample of the particle set
    estimate: Pose


@dataclass(frozen=True, slots=True)
class SensedState:
    """One tick of the LiDAR perception, as the simulator hands it to the controller."""

    pose: Pose
    people: tuple[PersonEstimate, ...]
    odometry: Twist
    tracking_lost: bool
    localisation_jump: bool
    faults_active: tuple[str, ...]


@dataclass
class _FaultState:
    faults: SensorFaults
    frozen_window: tuple[float, float] | None = None
    slip_window: tuple[float, float] | None = None
    occlusion_window: tuple[float, float] | None = None
    slip_sign: float = 1.0
    frozen_scan: LaserScan | None = None
    delayed: deque[LaserScan] = field(default_factory=deque)


@dataclass(frozen=True, slots=True)
class SensorReading:
    """One tick of the simulated sensors: the odometry increment and, at the LiDAR's rate, a
    scan (``None`` between scans, or while a delayed scan is still in transit)."""

    scan: LaserScan | None
    odometry: OdometryDelta
    faults_active: tuple[str, ...]


class SimulatedSensors:
    """The simulated LiDAR and wheel odometry of one robot, with the injected faults.

    What a robot's drivers hand its perception each tick, made from ground truth: the
    in-process simulation feeds it to :class:`LidarPerception` (:class:`SimulatedLidarSensing`),
    the ROS 2 simulated base publishes it on ``/scan`` and ``/odom``.
    """

    def __init__(
        self,
        *,
        world: World,
        params: RobotParams,
        rng_lidar: np.random.Generator,
        rng_odometry: np.random.Generator,
        rng_fault: np.random.Generator,
        start_pose: Pose,
    ) -> None:
        p = params.perception
        self.dt_s = 1.0 / params.planner.rate_hz
        self.mount = mount_from_params(p)
        self.lidar = SimulatedLidar(
            world=world,
            beams=p.lidar_beams,
            range_m=p.lidar_range_m,
            noise_m=p.lidar_range_noise_m,
            mount=self.mount,
            rng=rng_lidar,
        )
        self.odometry = WheelOdometry(
            translation_noise=p.odometry_translation_noise,
            rotation_noise=p.odometry_rotation_noise,
            drift_rad_per_m=p.odometry_drift_rad_per_m,
            scale_error=p.odometry_scale_error,
            rng=rng_odometry,
        )
        self._rng_fault = rng_fault
        self.scan_period_s = 1.0 / p.lidar_rate_hz
        self._next_scan_s = 0.0
        self._last_truth = start_pose
        self._faults = _FaultState(SensorFaults())

    def place(self, pose: Pose) -> None:
        """The robot was moved by hand to ``pose`` (the wheels did not turn)."""
        self._last_truth = pose

    def start_task(self, faults: SensorFaults | None) -> None:
        """A new task: its faults from now on."""
        self._faults = _FaultState(faults or SensorFaults())

    def _open_windows(self, t_s: float, distance_m: float | None) -> None:
        fs = self._faults
        f = fs.faults
        if distance_m is None or distance_m >= f.sensor_fault_at_distance_m:
            return
        if f.scan_frozen_s > 0 and fs.frozen_window is None:
            fs.frozen_window = (t_s, t_s + f.scan_frozen_s)
        if f.odometry_slip_m > 0 and fs.slip_window is None:
            fs.slip_window = (t_s, t_s + _SLIP_DURATION_S)
            fs.slip_sign = 1.0 if self._rng_fault.random() < 0.5 else -1.0
        if f.occlusion_s > 0 and fs.occlusion_window is None:
            fs.occlusion_window = (t_s, t_s + f.occlusion_s)

    @staticmethod
    def _in(window: tuple[float, float] | None, t_s: float) -> bool:
        return window is not None and window[0] <= t_s < window[1]

    def _occluder(self, robot: Pose, person: PersonState) -> PersonState:
        dx, dy = person.x_m - robot.x_m, person.y_m - robot.y_m
        d = math.hypot(dx, dy)
        ux, uy = (dx / d, dy / d) if d > 0 else (1.0, 0.0)
        ahead = min(_OCCLUDER_AHEAD_M, 0.5 * d)
        facing = math.atan2(-uy, -ux)  # faces the robot: shoulders square to the line of sight
        return PersonState(
            x_m=person.x_m - ahead * ux,
            y_m=person.y_m - ahead * uy,
            heading_rad=facing,
            vx_mps=person.vx_mps,
            vy_mps=person.vy_mps,
            breadth_m=_OCCLUDER_BREADTH_M,
            depth_m=_OCCLUDER_DEPTH_M,
            behaviour="occluder",
        )

    def measure(self, *, t_s: float, truth: Pose, people: Sequence[PersonState]) -> SensorReading:
        """Odometry since the last call and (at the LiDAR's rate) a scan, at ``t_s``."""
        active: list[str] = []
        fs = self._faults
        f = fs.faults
        nearest = min(
            (math.hypot(p.x_m - truth.x_m, p.y_m - truth.y_m) for p in people), default=None
        )
        self._open_windows(t_s, nearest)
        # odometry (with an injected slip: sideways motion that did not happen)
        odom = self.odometry.measure(self._last_truth, truth)
        self._last_truth = truth
        if self._in(fs.slip_window, t_s):
            extra = fs.slip_sign * f.odometry_slip_m * self.dt_s / _SLIP_DURATION_S
            odom = OdometryDelta(odom.dx_m, odom.dy_m + extra, odom.dtheta_rad)
            active.append("odometry_slip")
        # the scan, at the LiDAR's own rate
        scan: LaserScan | None = None
        if t_s + 1e-9 >= self._next_scan_s:
            self._next_scan_s = max(self._next_scan_s + self.scan_period_s, t_s)
            seen = list(people)
            if people and self._in(fs.occlusion_window, t_s):
                seen.append(self._occluder(truth, people[0]))
                active.append("occlusion")
            scan = self.lidar.scan(
                robot=truth, people=seen, t_s=t_s, dropout_probability=f.beam_dropout_probability
            )
            if f.beam_dropout_probability > 0:
                active.append("beam_dropout")
            if self._in(fs.frozen_window, t_s):
                if fs.frozen_scan is None:
                    fs.frozen_scan = scan
                scan = fs.frozen_scan
                active.append("scan_frozen")
            else:
                fs.frozen_scan = scan
            if f.scan_delay_s > 0:
                fs.delayed.append(scan)
                lag = round(f.scan_delay_s / self.scan_period_s)
                scan = fs.delayed.popleft() if len(fs.delayed) > lag else None
                active.append("scan_delay")
        return SensorReading(scan=scan, odometry=odom, faults_active=tuple(active))


class SimulatedLidarSensing:
    """Simulated LiDAR + odometry (:class:`SimulatedSensors`) feeding :class:`LidarPerception`.

    Parameters
    ----------
    world, params
        The store and the robot's parameters (``params.perception`` for the sensors and the
        pipeline, ``params.planner.people_tracking_range_m`` for the tracker's range).
    seed
        Seed sequence of the sensors' noise and the particle filter.
    start_pose
        The robot's true pose at the start.
    known_start
        ``True``: the filter starts at ``start_pose``; ``False``: it starts lost (uniform
        particles over the free space) and localises globally.
    record_frames
        Keep a :class:`PerceptionFrame` per tick (for ``--animate``).
    field
        A prebuilt likelihood field of ``world`` (they are immutable; share them).
    """

    def __init__(
        self,
        *,
        world: World,
        params: RobotParams,
        seed: np.random.SeedSequence,
        start_pose: Pose,
        known_start: bool = True,
        record_frames: bool = False,
        field: LikelihoodField | None = None,
    ) -> None:
        p = params.perception
        self.params = params
        self.dt_s = 1.0 / params.planner.rate_hz
        rng_lidar, rng_odom, rng_fault, seed_filter = seed.spawn(4)
        self.sensors = SimulatedSensors(
            world=world,
            params=params,
            rng_lidar=np.random.default_rng(rng_lidar),
            rng_odometry=np.random.default_rng(rng_odom),
            rng_fault=np.random.default_rng(rng_fault),
            start_pose=start_pose,
        )
        if field is None:
            field = LikelihoodField.for_world(world, resolution_m=p.mcl_field_resolution_m)
        self.perception = LidarPerception(
            field=field,
            params=p,
            mount=self.sensors.mount,
            seed=seed_filter,
            tracking_range_m=params.planner.people_tracking_range_m,
            robot_radius_m=params.body.footprint_radius_m,
        )
        self.record_frames = record_frames
        self.frames: list[PerceptionFrame] = []
        if known_start:
            self.perception.set_pose(start_pose)
        else:
            self.perception.set_unknown()

    def place(self, pose: Pose, *, known: bool = True) -> None:
        """The robot was moved by hand to ``pose``: the operator re-initialises the filter."""
        self.sensors.place(pose)
        if known:
            self.perception.set_pose(pose)
        else:
            self.perception.set_unknown()

    def start_task(self, faults: SensorFaults | None) -> None:
        """A new task: its faults from now on, and no people tracked yet."""
        self.sensors.start_task(faults)
        self.perception.reset_tracks()

    def sense(
        self,
        *,
        t_s: float,
        truth: Pose,
        people: Sequence[PersonState],
        suppress_people: bool = False,
        faults_active: list[str] | None = None,
    ) -> SensedState:
        """Scan and odometry at ``t_s`` from ground truth, then one pipeline update."""
        active = faults_active if faults_active is not None else []
        reading = self.sensors.measure(t_s=t_s, truth=truth, people=people)
        active.extend(reading.faults_active)
        scan, odom = reading.scan, reading.odometry
        out = self.perception.update(scan, odom, t_s, suppress_people=suppress_people)
        if self.record_frames:
            self._record(t_s, scan, out.pose)
        # The odometry delta is in the body frame of the tick's start; turned into the world
        # at the middle of the tick's turn (not at its end), a robot turning while it slides
        # does not report a sideways velocity it never had.
        th = out.pose.theta_rad - odom.dtheta_rad / 2.0
        c, s = math.cos(th), math.sin(th)
        velocity = Twist(
            (c * odom.dx_m - s * odom.dy_m) / self.dt_s,
            (s * odom.dx_m + c * odom.dy_m) / self.dt_s,
            odom.dtheta_rad / self.dt_s,
        )
        return SensedState(
            pose=out.pose,
            people=out.people,
            odometry=velocity,
            tracking_lost=out.tracking_lost,
            localisation_jump=out.localisation_jump,
            faults_active=tuple(active),
        )

    def _record(self, t_s: float, scan: LaserScan | None, estimate: Pose) -> None:
        if scan is None:
            pts = self.frames[-1].scan_xy if self.frames else np.zeros((0, 2))
        else:
            pts = scan.points_world(self.perception.mount.sensor_pose(estimate))[::2]
        particles = self.perception.mcl.particles
        step = max(1, len(particles) // 300)
        self.frames.append(
            PerceptionFrame(
                t_s, pts.astype(np.float32), particles[::step, :2].astype(np.float32), estimate
            )
        )
