"""``study_app_controller``: our controller as a ROS 2 node (``study-app robot --ros2``).

Subscribes ``scan`` (sensor_msgs/LaserScan) and ``odom`` (nav_msgs/Odometry), both with the
sensor-data QoS (best effort: it takes reliable and best-effort publishers alike); publishes
``cmd_vel`` (geometry_msgs/Twist, body frame; TwistStamped with ``cmd_vel_stamped``) at the
control rate while it drives, its pose estimate with the particle filter's covariance on
``study_app/pose`` (geometry_msgs/PoseWithCovarianceStamped - not ``amcl_pose``, which Nav2's
AMCL publishes), its state on ``study_app/state`` (std_msgs/String, JSON), markers on
``study_app/markers`` (visualization_msgs/MarkerArray) and ``/diagnostics``
(diagnostic_msgs/DiagnosticArray, once a second); takes ``study_app/goal_pose``
(geometry_msgs/PoseStamped in the map frame: not RViz's ``goal_pose``, so a goal meant for Nav2
does not move this robot too) and ``initialpose`` (PoseWithCovarianceStamped). Every topic name
is a parameter (``*_topic``); names are relative, so ``--ros-args -r __ns:=/robot1`` or
``-r scan:=/front/scan`` work as ROS users expect.

A scan or odometry whose header stamp is zero or does not advance is not a fresh reading: the
node logs why (once a second) and, once the last fresh one is older than ``SENSOR_TIMEOUT_S``,
the backend holds the robot still (never a drive without perception).

rclpy spins in a background thread that only stores the latest messages and hands goals to
the asyncio loop, where the controller (``controller.Ros2Controller``) and the WebSocket link
(``link.server.ControllerServer``) run: the controller's state is touched by one thread only.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from study_app.robot.link import messages as m
from study_app.robot.params import RobotParams
from study_app.robot.perception.scan import LaserScan
from study_app.robot.ros2 import conversions as conv
from study_app.robot.ros2.backend import (
    GroundTruth,
    Odometry,
    Ros2Backend,
    TickReport,
)
from study_app.robot.ros2.controller import Ros2Controller
from study_app.robot.ros2.markers import LIFETIME_S, marker_specs
from study_app.robot.ros2.perception import ScanPerception
from study_app.robot.types import Condition, PersonState, Pose, VelocityCommand
from study_app.robot.world import World

logger = logging.getLogger(__name__)

NODE_NAME = "study_app_controller"
# odometry or scans older than this are not used (ours: five ticks at 10 Hz)
SENSOR_TIMEOUT_S = 0.5
# /diagnostics once a second (as diagnostic_updater does by default)
DIAGNOSTICS_PERIOD_S = 1.0
TOPICS = {
    "scan_topic": "scan",
    "odom_topic": "odom",
    "cmd_vel_topic": "cmd_vel",
    "pose_topic": "study_app/pose",
    "goal_topic": "study_app/goal_pose",
    "initialpose_topic": "initialpose",
}


def mocap_person(pose: Pose, stamp_s: float, last: tuple[float, Pose] | None) -> PersonState:
    """The participant from one motion-capture pose (a rigid body on the shoulders: its yaw is
    where the chest faces), the velocity from the pose before it."""
    vx = vy = 0.0
    if last is not None and stamp_s > last[0]:
        dt_s = stamp_s - last[0]
        vx, vy = (pose.x_m - last[1].x_m) / dt_s, (pose.y_m - last[1].y_m) / dt_s
    heading = math.atan2(vy, vx) if math.hypot(vx, vy) > 0.2 else pose.theta_rad
    turn = math.atan2(math.sin(pose.theta_rad - heading), math.cos(pose.theta_rad - heading))
    return PersonState(
        x_m=pose.x_m,
        y_m=pose.y_m,
        heading_rad=heading,
        vx_mps=vx,
        vy_mps=vy,
        shoulder_turn_rad=turn,
        behaviour="mocap",
    )


def _wrong_frame(what: str, got: str, want: str, parameter: str) -> str | None:
    """Why a message in another frame than the parameter says is not used (an empty frame_id
    says nothing and passes): the mount and the odometry are only right in their frames."""
    if not got or got.lstrip("/") == want.lstrip("/"):
        return None
    return (
        f"{what} messages are in frame {got!r} but {parameter} is {want!r}: set {parameter} "
        "(and for the laser its mount, laser_x_m/laser_y_m/laser_yaw_rad)"
    )


class _Freshness:
    """When a sensor's last *fresh* reading came: a stamp that is zero or not later than the
    last one does not count (a driver with a frozen clock), and says why (for the log)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.at = -math.inf  # time.monotonic() of the last fresh reading
        self.stamp_s = -math.inf
        self.problem: str | None = None

    def saw(self, stamp_s: float | None) -> bool:
        if not stamp_s:
            self.problem = f"{self.name} messages have a zero header stamp"
            return False
        if stamp_s <= self.stamp_s:
            self.problem = (
                f"{self.name} stamps do not advance ({stamp_s:.3f} s after {self.stamp_s:.3f} s)"
            )
            return False
        self.stamp_s, self.at, self.problem = stamp_s, time.monotonic(), None
        return True

    def fresh(self) -> bool:
        return time.monotonic() - self.at <= SENSOR_TIMEOUT_S


@dataclass(frozen=True, slots=True)
class NodeSettings:
    """Start-up values of the node's ROS parameters (the command line's flags)."""

    rotation: bool = True
    slide: bool = True
    map_frame: str = "map"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    laser_frame: str = "base_laser"
    # the simulated base's truth topic (rehearsals and tests only); empty on a real robot
    ground_truth_topic: str = ""
    # where the laser sits on the body (REP 105 base_link -> base_laser), metres / rad
    laser_x_m: float = 0.0
    laser_y_m: float = 0.0
    laser_yaw_rad: float = 0.0
    # "tf": the mount from TF (base_frame -> laser_frame, /tf_static) where tf2_ros is
    # importable, the laser_* parameters otherwise; "parameters": always those
    laser_mount_source: str = "tf"
    # cmd_vel as geometry_msgs/TwistStamped (Jazzy-era drivers) instead of Twist
    cmd_vel_stamped: bool = False
    # "internal" (our particle filter) or "external": the pose from external_pose_topic
    localisation: str = "internal"
    external_pose_topic: str = "amcl_pose"
    # a motion-capture system's pose of the participant (geometry_msgs/PoseStamped in the map
    # frame): recorded as person_truth, the outside truth the app measures the crossing on
    mocap_topic: str = ""


def _condition_json(condition: Condition) -> dict[str, Any]:
    """The condition on /study_app/state: the two switches when that is all it sets (what
    the ROS parameters show), else its label and overrides (protocol revision 3)."""
    try:
        return m.condition_wire(condition, revision=1)
    except ValueError:
        return m.condition_wire(condition)


class ControllerNode:
    """The rclpy side of the controller: implements `RobotIO` for `Ros2Backend`."""

    def __init__(self, *, settings: NodeSettings, loop: asyncio.AbstractEventLoop) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist, TwistStamped
        from nav_msgs.msg import Odometry as OdometryMsg
        from rcl_interfaces.msg import SetParametersResult
        from rclpy.node import Node
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray

        self._SetParametersResult = SetParametersResult
        self.loop = loop
        self.node = Node(NODE_NAME)
        node = self.node
        self.params: dict[str, bool] = {
            "rotation": bool(node.declare_parameter("rotation", settings.rotation).value),
            "slide": bool(node.declare_parameter("slide", settings.slide).value),
        }
        self.map_frame = str(node.declare_parameter("map_frame", settings.map_frame).value)
        self.odom_frame = str(node.declare_parameter("odom_frame", settings.odom_frame).value)
        self.base_frame = str(node.declare_parameter("base_frame", settings.base_frame).value)
        self.laser_frame = str(node.declare_parameter("laser_frame", settings.laser_frame).value)
        truth_topic = str(
            node.declare_parameter("ground_truth_topic", settings.ground_truth_topic).value
        )
        self.laser_mount = Pose(
            float(node.declare_parameter("laser_x_m", settings.laser_x_m).value),
            float(node.declare_parameter("laser_y_m", settings.laser_y_m).value),
            float(node.declare_parameter("laser_yaw_rad", settings.laser_yaw_rad).value),
        )
        self.laser_mount_source = str(
            node.declare_parameter("laser_mount_source", settings.laser_mount_source).value
        )
        if self.laser_mount_source not in ("tf", "parameters"):
            raise ValueError(
                f"laser_mount_source must be tf or parameters, got {self.laser_mount_source!r}"
            )
        self.topics = {
            name: str(node.declare_parameter(name, default).value)
            for name, default in TOPICS.items()
        }
        self.cmd_vel_stamped = bool(
            node.declare_parameter("cmd_vel_stamped", settings.cmd_vel_stamped).value
        )
        self.localisation = str(node.declare_parameter("localisation", settings.localisation).value)
        if self.localisation not in ("internal", "external"):
            raise ValueError(
                f"localisation must be internal or external, got {self.localisation!r}"
            )
        external_topic = str(
            node.declare_parameter("external_pose_topic", settings.external_pose_topic).value
        )
        self._external: Pose | None = None
        mocap_topic = str(node.declare_parameter("mocap_topic", settings.mocap_topic).value)
        self._mocap: tuple[float, PersonState] | None = None  # (monotonic time, person)
        self._mocap_last: tuple[float, Pose] | None = None  # (stamp, pose) for the velocity
        self._odom: Odometry | None = None
        self._odom_fresh = _Freshness("odom")
        self._scan_fresh = _Freshness("scan")
        self._warned_at = -math.inf
        self._diagnosed_at = -math.inf
        self._scan: LaserScan | None = None
        self._truth: GroundTruth | None = None
        self.on_goal: Callable[[Pose], None] | None = None
        self.on_initial_pose: Callable[[Pose], None] | None = None
        self.on_condition: Callable[[Condition], str | None] | None = None

        t = self.topics
        self.cmd_pub = node.create_publisher(
            TwistStamped if self.cmd_vel_stamped else Twist, t["cmd_vel_topic"], 10
        )
        self.pose_pub = node.create_publisher(PoseWithCovarianceStamped, t["pose_topic"], 10)
        self.state_pub = node.create_publisher(String, "study_app/state", 10)
        self.marker_pub = node.create_publisher(MarkerArray, "study_app/markers", 10)
        self.diagnostics_pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # best effort takes a reliable publisher too; a reliable subscriber hears nothing
        # from a best-effort driver (many publish odometry and scans that way)
        node.create_subscription(
            OdometryMsg, t["odom_topic"], self._on_odom, qos_profile_sensor_data
        )
        node.create_subscription(LaserScan, t["scan_topic"], self._on_scan, qos_profile_sensor_data)
        node.create_subscription(PoseStamped, t["goal_topic"], self._on_goal, 10)
        node.create_subscription(
            PoseWithCovarianceStamped, t["initialpose_topic"], self._on_initial, 10
        )
        if truth_topic:
            node.create_subscription(String, truth_topic, self._on_truth, 10)
        if mocap_topic:
            node.create_subscription(PoseStamped, mocap_topic, self._on_mocap, 10)
        if self.localisation == "external":
            node.create_subscription(
                PoseWithCovarianceStamped, external_topic, self._on_external_pose, 10
            )
        node.add_on_set_parameters_callback(self._on_parameters)

    # ------------------------------------------------------------------ RobotIO
    def latest_odometry(self) -> Odometry | None:
        """The last fresh ``/odom``; None once it is older than ``SENSOR_TIMEOUT_S`` (a dead
        base driver, a frozen clock: the backend then commands zero and flags a safety stop)."""
        if not self._odom_fresh.fresh():
            self._warn_stale(self._odom_fresh)
            return None
        return self._odom

    def latest_scan(self) -> LaserScan | None:
        """The last fresh ``/scan``; None once it is stale (the backend holds still)."""
        if not self._scan_fresh.fresh():
            self._warn_stale(self._scan_fresh)
            return None
        return self._scan

    def _warn_stale(self, sensor: _Freshness) -> None:
        now = time.monotonic()
        if now - self._warned_at < 1.0 or sensor.at == -math.inf and sensor.problem is None:
            return  # once a second; nothing ever received is the start-up, not a fault
        self._warned_at = now
        why = sensor.problem or f"no {sensor.name} for {now - sensor.at:.1f} s"
        self.node.get_logger().warning(f"{why}: the robot holds still until fresh readings come")

    def stale_inputs(self) -> list[str]:
        return [s.name for s in (self._odom_fresh, self._scan_fresh) if not s.fresh()]

    def latest_truth(self) -> GroundTruth | None:
        return self._truth

    def latest_external_pose(self) -> Pose | None:
        return self._external

    def latest_mocap_person(self) -> PersonState | None:
        if self._mocap is None or time.monotonic() - self._mocap[0] > SENSOR_TIMEOUT_S:
            return None
        return self._mocap[1]

    def send_command(self, command: VelocityCommand) -> None:
        if not self.cmd_vel_stamped:
            self.cmd_pub.publish(conv.twist_msg(command))
            return
        from geometry_msgs.msg import TwistStamped

        msg = TwistStamped()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = self.base_frame
        msg.twist = conv.twist_msg(command)
        self.cmd_pub.publish(msg)

    def report(self, report: TickReport) -> None:
        from std_msgs.msg import String

        stamp = self.node.get_clock().now().to_msg()
        self.pose_pub.publish(self._pose_msg(report, stamp))
        state = String()
        state.data = json.dumps(self._state(report))
        self.state_pub.publish(state)
        self.marker_pub.publish(self._markers(report, stamp))
        now = time.monotonic()
        if now - self._diagnosed_at >= DIAGNOSTICS_PERIOD_S:
            self._diagnosed_at = now
            self.diagnostics_pub.publish(self._diagnostics(report, stamp))

    # ------------------------------------------------------------------ callbacks (rclpy thread)
    def _on_odom(self, msg: Any) -> None:
        wrong = _wrong_frame("odom", msg.header.frame_id, self.odom_frame, "odom_frame") or (
            _wrong_frame("odom child", msg.child_frame_id, self.base_frame, "base_frame")
        )
        if wrong is not None:
            self._odom_fresh.problem = wrong
            return
        odom = conv.odometry_from_msg(msg)
        if self._odom_fresh.saw(odom.stamp_s):
            self._odom = odom

    def _on_scan(self, msg: Any) -> None:
        wrong = _wrong_frame("scan", msg.header.frame_id, self.laser_frame, "laser_frame")
        if wrong is not None:
            self._scan_fresh.problem = wrong
            return
        scan = conv.scan_from_msg(msg)
        if self._scan_fresh.saw(scan.t_s):
            self._scan = scan

    def _on_mocap(self, msg: Any) -> None:
        if msg.header.frame_id and msg.header.frame_id.lstrip("/") != self.map_frame:
            self.node.get_logger().error(
                f"mocap pose in frame {msg.header.frame_id!r} ignored: expected {self.map_frame!r}"
            )
            return
        pose = conv.pose_from_msg(msg.pose)
        stamp_s = conv.stamp_to_s(msg.header.stamp) or time.monotonic()
        self._mocap = (time.monotonic(), mocap_person(pose, stamp_s, self._mocap_last))
        self._mocap_last = (stamp_s, pose)

    def _on_external_pose(self, msg: Any) -> None:
        if msg.header.frame_id and msg.header.frame_id.lstrip("/") != self.map_frame:
            self.node.get_logger().error(
                f"external pose in frame {msg.header.frame_id!r} ignored: expected "
                f"{self.map_frame!r}"
            )
            return
        self._external = conv.pose_from_msg(msg.pose.pose)

    def _on_truth(self, msg: Any) -> None:
        try:
            self._truth = conv.truth_from_json(msg.data)
        except (ValueError, KeyError, TypeError) as exc:
            self.node.get_logger().warning(f"ignoring a bad ground-truth message: {exc}")

    def _on_goal(self, msg: Any) -> None:
        if msg.header.frame_id and msg.header.frame_id != self.map_frame:
            self.node.get_logger().error(
                f"goal_pose in frame {msg.header.frame_id!r} refused: goals are in "
                f"{self.map_frame!r} (no tf2 here to transform them)"
            )
            return
        if self.on_goal is not None:
            self.loop.call_soon_threadsafe(self.on_goal, conv.pose_from_msg(msg.pose))

    def _on_initial(self, msg: Any) -> None:
        if msg.header.frame_id and msg.header.frame_id != self.map_frame:
            self.node.get_logger().error(
                f"initialpose in frame {msg.header.frame_id!r} refused: expected {self.map_frame!r}"
            )
            return
        if self.on_initial_pose is not None:
            self.loop.call_soon_threadsafe(self.on_initial_pose, conv.pose_from_msg(msg.pose.pose))

    def _on_parameters(self, parameters: list[Any]) -> Any:
        wanted = dict(self.params)
        for p in parameters:
            if p.name in ("rotation", "slide"):
                if not isinstance(p.value, bool):
                    return self._SetParametersResult(
                        successful=False, reason=f"{p.name} must be a bool, got {p.value!r}"
                    )
                wanted[p.name] = p.value
            elif p.name in (
                "map_frame",
                "odom_frame",
                "base_frame",
                "laser_frame",
                "ground_truth_topic",
                "laser_x_m",
                "laser_y_m",
                "laser_yaw_rad",
                "laser_mount_source",
                "cmd_vel_stamped",
                "localisation",
                "external_pose_topic",
                "mocap_topic",
                *TOPICS,
            ):
                return self._SetParametersResult(
                    successful=False, reason=f"{p.name} is read at start-up; restart the node"
                )
        condition = Condition.from_switches(
            rotation=bool(wanted["rotation"]), slide=bool(wanted["slide"])
        )
        if wanted != self.params and self.on_condition is not None:
            future = asyncio.run_coroutine_threadsafe(self._apply(condition), self.loop)
            problem = future.result(timeout=5.0)
            if problem is not None:
                return self._SetParametersResult(successful=False, reason=problem)
        self.params = wanted
        return self._SetParametersResult(successful=True)

    async def _apply(self, condition: Condition) -> str | None:
        assert self.on_condition is not None
        return self.on_condition(condition)

    def mirror_condition(self, condition: Condition) -> None:
        """Show a condition set over the WebSocket link in the ROS parameters."""
        from rclpy.parameter import Parameter

        wanted = {"rotation": condition.rotation, "slide": condition.slide}
        if wanted == self.params:
            return
        self.params = wanted
        self.node.set_parameters(
            [
                Parameter("rotation", value=condition.rotation),
                Parameter("slide", value=condition.slide),
            ]
        )

    # ------------------------------------------------------------------ messages out
    def _pose_msg(self, report: TickReport, stamp: Any) -> Any:
        from geometry_msgs.msg import PoseWithCovarianceStamped

        msg = PoseWithCovarianceStamped()
        msg.header.stamp = stamp
        msg.header.frame_id = self.map_frame
        conv.fill_pose(msg.pose.pose, report.pose)
        cov = [0.0] * 36
        cov[0] = cov[7] = report.position_std_m**2
        cov[35] = report.heading_std_rad**2
        msg.pose.covariance = cov
        return msg

    def _state(self, report: TickReport) -> dict[str, Any]:
        def finite(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else v

        return {
            "t_s": round(report.t_s, 3),
            "activity": report.activity,
            "phase": report.phase,
            "condition": _condition_json(report.condition),
            "pose": report.pose.to_dict(),
            "goal": None if report.goal is None else report.goal.to_dict(),
            "command": None if report.command is None else report.command.to_dict(),
            "people": [
                {k: finite(v) if isinstance(v, float) else v for k, v in p.to_dict().items()}
                for p in report.people
            ],
            "tracking_lost": report.tracking_lost,
            "t_cross_s": finite(report.t_cross_s),
            "rotation_state": report.rotation_state,
            "step_side": report.step_side,
            "safety_stop": report.safety_stop,
            "position_std_m": finite(report.position_std_m),
            "heading_std_rad": finite(report.heading_std_rad),
        }

    def _diagnostics(self, report: TickReport, stamp: Any) -> Any:
        """One DiagnosticStatus per concern: localisation, people tracking, inputs, safety."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        def status(name: str, level: int, message: str, **values: Any) -> Any:
            st = DiagnosticStatus()
            st.level = level.to_bytes(1, "little")
            st.name = f"{NODE_NAME}: {name}"
            st.hardware_id = self.base_frame
            st.message = message
            st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
            return st

        ok, warn, error = 0, 1, 2
        fit = report.localisation_fit
        localised = report.localised
        loc_level = ok if localised or localised is None else warn
        stale = sorted(set(self.stale_inputs()) | set(report.missing_inputs))
        out = DiagnosticArray()
        out.header.stamp = stamp
        out.status = [
            status(
                "localisation",
                loc_level,
                "converged" if loc_level == ok else "not converged: check /initialpose",
                std_xy_m=f"{report.position_std_m:.3f}",
                std_theta_rad=f"{report.heading_std_rad:.3f}",
                fit="" if fit is None else f"{fit:.2f}",
            ),
            status(
                "people tracking",
                warn if report.tracking_lost else ok,
                "the tracked person was lost" if report.tracking_lost else "ok",
                tracks=len(report.people),
            ),
            status(
                "inputs",
                error if stale else ok,
                f"stale: {', '.join(stale)}" if stale else "odom and scan fresh",
                odom_problem=self._odom_fresh.problem or "",
                scan_problem=self._scan_fresh.problem or "",
            ),
            status(
                "safety",
                warn if report.safety_stop else ok,
                "safety stop" if report.safety_stop else "ok",
                phase=report.phase,
            ),
        ]
        return out

    def _markers(self, report: TickReport, stamp: Any) -> Any:
        from visualization_msgs.msg import Marker, MarkerArray

        out = MarkerArray()
        for spec in marker_specs(
            pose=report.pose,
            goal=report.goal,
            people=report.people,
            footprint_radius_m=report.footprint_radius_m,
        ):
            mk = Marker()
            mk.header.stamp = stamp
            mk.header.frame_id = self.map_frame
            mk.ns, mk.id, mk.type, mk.action = spec.ns, spec.ident, spec.kind, Marker.ADD
            conv.fill_pose(mk.pose, spec.pose, spec.z_m)
            mk.scale.x, mk.scale.y, mk.scale.z = spec.scale
            mk.color.r, mk.color.g, mk.color.b, mk.color.a = spec.rgba
            mk.lifetime.nanosec = int(LIFETIME_S * 1e9)
            out.markers.append(mk)
        return out


def _laser_mount(io: ControllerNode) -> Pose:
    """The laser's mount: from TF where it can be read (``tf_mount.py``), else the laser_*
    parameters; a TF mount that differs from parameters set by hand is said in the log."""
    from study_app.robot.ros2.tf_mount import read_mount_from_tf

    log = io.node.get_logger()
    given = io.laser_mount
    if io.laser_mount_source == "parameters":
        return given
    from_tf = read_mount_from_tf(
        io.node,
        base_frame=io.base_frame,
        laser_frame=io.laser_frame,
        timeout_s=3.0,
        log=log.info,
    )
    if from_tf is None:
        return given
    log.info(
        f"laser mount from TF {io.base_frame} -> {io.laser_frame}: x {from_tf.x_m:.3f} m, "
        f"y {from_tf.y_m:.3f} m, yaw {from_tf.theta_rad:.3f} rad"
    )
    moved_m = math.hypot(from_tf.x_m - given.x_m, from_tf.y_m - given.y_m)
    turned = abs(math.remainder(from_tf.theta_rad - given.theta_rad, 2 * math.pi))
    if given != Pose(0.0, 0.0, 0.0) and (moved_m > 0.01 or turned > math.radians(1.0)):
        log.warning(
            f"the laser_* parameters (x {given.x_m:.3f}, y {given.y_m:.3f}, yaw "
            f"{given.theta_rad:.3f}) differ from TF: TF is used (laser_mount_source:=parameters "
            "to use them)"
        )
    return from_tf


def spin_in_thread(node: Any) -> tuple[Any, threading.Thread]:
    """Spin ``node`` in a daemon thread; returns (executor, thread)."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin() -> None:
        try:
            executor.spin()
        except Exception:  # shutdown while spinning
            logger.debug("executor stopped", exc_info=True)

    thread = threading.Thread(target=spin, name="rclpy-spin", daemon=True)
    thread.start()
    return executor, thread


async def run_controller_node(
    *,
    world: World,
    params: RobotParams,
    start_pose: Pose,
    settings: NodeSettings,
    host: str,
    port: int,
    ros_args: list[str],
    ready: Callable[[int], None],
    stop: asyncio.Event,
    token: str | None = None,
) -> None:
    """Run the node and the WebSocket link until ``stop`` is set.

    ``token``: the shared secret the app must send in its hello (None: loopback clients only).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from study_app.robot.link.server import ControllerServer, ServerConfig

    loop = asyncio.get_running_loop()
    # the asyncio loop handles SIGINT/SIGTERM (a clean stop sends a last zero command)
    rclpy.init(args=["study-app", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    io = ControllerNode(settings=settings, loop=loop)
    perception = ScanPerception(world=world, params=params, laser_mount=_laser_mount(io))
    # with use_sim_time the control loop and the controller's timers run on /clock: a
    # simulation at half speed gets its ticks at half the wall rate, and a turn its whole time
    sim_time = bool(io.node.get_parameter("use_sim_time").value)
    ros_clock = io.node.get_clock()
    clock = (lambda: ros_clock.now().nanoseconds * 1e-9) if sim_time else time.monotonic
    backend = Ros2Backend(
        world=world,
        params=params,
        io=io,
        start_pose=start_pose,
        perception=perception,
        clock=clock,
        external_localisation=io.localisation == "external",
    )
    controller = Ros2Controller(backend=backend, clock=clock if sim_time else None)
    log = io.node.get_logger()

    def configure(condition: Condition) -> str | None:
        reply = controller.handle(
            m.Configure(
                type="configure",
                id="ros-parameters",
                condition=m.ConditionBody.from_condition(condition, revision=1),
            )
        )
        return None if reply["ok"] else str(reply["error"])

    def on_goal(pose: Pose) -> None:
        try:
            controller.go_to_pose(pose)
            log.info(f"goal_pose ({pose.x_m:.2f}, {pose.y_m:.2f}, {pose.theta_rad:.2f}) accepted")
        except ValueError as exc:
            log.error(f"goal_pose refused: {exc}")

    def on_initial_pose(pose: Pose) -> None:
        try:
            controller.set_pose(pose)
            log.info(f"initialpose ({pose.x_m:.2f}, {pose.y_m:.2f}, {pose.theta_rad:.2f}) set")
        except ValueError as exc:
            log.error(f"initialpose refused: {exc}")

    def on_event(message: dict[str, Any]) -> None:
        if message["kind"] == "condition_set":
            condition = Condition.from_dict(message["payload"]["condition"])
            io.mirror_condition(condition)

    io.on_goal, io.on_initial_pose, io.on_condition = on_goal, on_initial_pose, configure
    controller.subscribe(on_event)
    problem = configure(
        Condition.from_switches(
            rotation=bool(io.params["rotation"]), slide=bool(io.params["slide"])
        )
    )
    if problem is not None:
        log.error(problem)
    server = ControllerServer(controller, config=ServerConfig(token=token))
    executor, thread = spin_in_thread(io.node)

    async def idle_loop() -> None:
        # the pose estimate, state and markers keep coming while no goal runs
        tick_s = backend.dt_s
        next_tick = loop.time()
        while True:
            if not controller.busy:
                backend.idle_tick()
            next_tick += tick_s
            await asyncio.sleep(max(0.0, next_tick - loop.time()))

    idle = loop.create_task(idle_loop())
    try:
        bound = await server.start(host, port)
        ready(bound)
        await stop.wait()
    finally:
        idle.cancel()
        await server.close()
        io.send_command(VelocityCommand())
        executor.shutdown(timeout_sec=1.0)
        io.node.destroy_node()
        rclpy.try_shutdown()
        thread.join(timeout=2.0)
