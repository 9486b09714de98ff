"""A more honest simulated base than exact execution: latency, acceleration and jerk, odometry.

``robot_model.step_robot`` executes a command exactly within the acceleration limit, from the
next instant on. A real omni base (the paper's QFS-02, Sec. 4.1) does not:

- **command latency**: a velocity command reaches the motors ``latency_s`` after it was sent
  (ours: 0.02 s - serial link plus motor-driver cycle);
- **acceleration and jerk limits**: the wheel controllers ramp the acceleration, at most
  ``max_jerk_mps3`` (ours: 10 m/s^3, so 0.8 m/s^2 is reached in 0.08 s) and
  ``max_angular_jerk_radps3`` (ours: 40 rad/s^3), on top of the body's acceleration limits;
  the velocity follows the command with a time constant of ``tracking_time_s`` (ours:
  0.05 s), which the jerk limit then shapes. Together the base turns ~0.1 s late; the
  navigator stops its turns that much early (``NavigatorParams.base_lag_s``) - without it
  the 60 degree turn overshoots by ~6.5 degrees. A lab whose base is slower should measure
  its lag and set ``base_lag_s``;
- **odometry noise**: the wheel odometry the controller gets is the true velocity with a
  relative error ``odometry_scale_noise`` (ours: 1 % std, drawn once per run - wheel radius
  and slip) and white noise ``odometry_noise_mps`` (ours: 5 mm/s std) and
  ``odometry_yaw_noise_radps`` (ours: 0.005 rad/s std) per tick.

The base is integrated in ``substeps`` per tick. Deterministic for its generator. It is the
default of every simulation (``StoreSimulation``, ``sim.run.simulate``, scenarios, the app's
simulated robot); with ``BaseParams(ideal=True)`` it is exactly ``step_robot``, for unit
tests that need exact execution.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from study_app.robot.geometry import wrap_angle
from study_app.robot.params import RobotBodyParams
from study_app.robot.robot_model import RobotState, step_robot
from study_app.robot.types import Pose, Twist, VelocityCommand


class BaseParams(BaseModel):
    """How far the simulated base departs from an exact one (all ours, see the module)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    ideal: bool = Field(False, description="execute commands exactly (robot_model.step_robot)")
    latency_s: float = Field(0.02, ge=0, le=0.5, description="command to motors")
    max_jerk_mps3: float = Field(10.0, gt=0, description="linear jerk limit")
    max_angular_jerk_radps3: float = Field(40.0, gt=0, description="angular jerk limit")
    tracking_time_s: float = Field(0.05, gt=0, description="velocity loop time constant")
    odometry_scale_noise: float = Field(0.01, ge=0, description="relative odometry error")
    odometry_noise_mps: float = Field(0.005, ge=0, description="white noise on odometry")
    odometry_yaw_noise_radps: float = Field(0.005, ge=0, description="white noise on yaw rate")
    substeps: int = Field(4, ge=1, le=50, description="integration steps per tick")


class SimulatedBase:
    """The robot's true motion under commands, and the odometry it reports."""

    def __init__(
        self,
        *,
        state: RobotState,
        body: RobotBodyParams,
        dt_s: float,
        rng: np.random.Generator,
        params: BaseParams | None = None,
    ) -> None:
        if dt_s <= 0:
            raise ValueError(f"dt_s must be positive, got {dt_s}")
        self.params = params or BaseParams()
        self.body = body
        self.dt_s = dt_s
        self._rng = rng
        self._scale = 1.0 + float(rng.normal(0.0, self.params.odometry_scale_noise))
        self.reset(state)

    def reset(self, state: RobotState) -> None:
        """Put the base at ``state`` (teleport), at rest inside: no queued commands."""
        self.state = state
        self._ax = self._ay = self._alpha = 0.0
        self._queue: deque[tuple[float, VelocityCommand]] = deque()
        self._active = VelocityCommand()
        self._t = 0.0

    def odometry(self) -> Twist:
        """The velocity the wheel odometry reports (world frame, noisy)."""
        p = self.params
        v = self.state.velocity
        if p.ideal:
            return v
        noise = self._rng.normal(0.0, 1.0, 3)
        return Twist(
            v.vx_mps * self._scale + p.odometry_noise_mps * float(noise[0]),
            v.vy_mps * self._scale + p.odometry_noise_mps * float(noise[1]),
            v.omega_radps * self._scale + p.odometry_yaw_noise_radps * float(noise[2]),
        )

    def step(self, command: VelocityCommand) -> RobotState:
        """Send ``command`` now and advance one tick."""
        p = self.params
        if p.ideal:
            self.state = step_robot(self.state, command, dt_s=self.dt_s, body=self.body)
            return self.state
        self._queue.append((self._t + p.latency_s, command))
        h = self.dt_s / p.substeps
        body = self.body
        # the sub-steps run on plain floats and local constants (this loop runs 40 times per
        # simulated second); the state is built once per tick
        max_speed = body.max_linear_speed_mps
        max_accel = body.max_linear_accel_mps2
        max_w = body.max_angular_speed_radps
        max_alpha = body.max_angular_accel_radps2
        tracking_s = p.tracking_time_s
        max_da = p.max_jerk_mps3 * h
        dalpha = p.max_angular_jerk_radps3 * h
        pose, vel = self.state.pose, self.state.velocity
        x, y, theta = pose.x_m, pose.y_m, pose.theta_rad
        vel_vx, vel_vy, vel_w = vel.vx_mps, vel.vy_mps, vel.omega_radps
        acc_x, acc_y, acc_w = self._ax, self._ay, self._alpha
        queue = self._queue
        for _ in range(p.substeps):
            while queue and queue[0][0] <= self._t + 1e-9:
                self._active = queue.popleft()[1]
            command = self._active
            # the active command in the world frame (robot_model.body_to_world, inlined)
            c = math.cos(theta)
            s = math.sin(theta)
            tx = command.vx_mps * c - command.vy_mps * s
            ty = command.vx_mps * s + command.vy_mps * c
            speed = math.hypot(tx, ty)
            if speed > max_speed:
                tx *= max_speed / speed
                ty *= max_speed / speed
            # wanted acceleration of the velocity loop, within the acceleration limit
            ax = (tx - vel_vx) / tracking_s
            ay = (ty - vel_vy) / tracking_s
            a = math.hypot(ax, ay)
            if a > max_accel:
                ax *= max_accel / a
                ay *= max_accel / a
            # jerk: the acceleration itself changes at a bounded rate
            dax, day = ax - acc_x, ay - acc_y
            da = math.hypot(dax, day)
            if da > max_da:
                dax *= max_da / da
                day *= max_da / da
            acc_x += dax
            acc_y += day
            vx = vel_vx + acc_x * h
            vy = vel_vy + acc_y * h
            # no overshoot past the target from the jerk-limited tail
            if (tx - vel_vx) * (tx - vx) < 0:
                vx, acc_x = tx, 0.0
            if (ty - vel_vy) * (ty - vy) < 0:
                vy, acc_y = ty, 0.0
            w_target = max(-max_w, min(max_w, command.omega_radps))
            alpha = (w_target - vel_w) / tracking_s
            alpha = max(-max_alpha, min(max_alpha, alpha))
            acc_w = max(acc_w - dalpha, min(acc_w + dalpha, alpha))
            w = vel_w + acc_w * h
            if (w_target - vel_w) * (w_target - w) < 0:
                w, acc_w = w_target, 0.0
            x = x + 0.5 * (vel_vx + vx) * h
            y = y + 0.5 * (vel_vy + vy) * h
            theta = wrap_angle(theta + 0.5 * (vel_w + w) * h)
            vel_vx, vel_vy, vel_w = vx, vy, w
            self._t += h
        self._ax, self._ay, self._alpha = acc_x, acc_y, acc_w
        self.state = RobotState(Pose(x, y, theta), Twist(vel_vx, vel_vy, vel_w))
        return self.state
