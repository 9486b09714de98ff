"""Real ``study-app sim-base --ros2`` and ``study-app robot --ros2`` processes over Fast DDS.

Every graph gets its own ROS_DOMAIN_ID (from the test process's pid and a counter), so tests
and other runs on the machine never hear each other, and discovery stays on the loopback
interface (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
"""

from __future__ import annotations

import itertools
import math
import os
import select
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from typing import Any

from tests.robot_link._harness import study_app_command

_counter = itertools.count()


def fresh_domain_id() -> int:
    """A ROS domain of its own for one graph (Fast DDS takes 0..232)."""
    return 1 + (os.getpid() * 7 + next(_counter) * 13) % 230


def ros_env(domain_id: int) -> dict[str, str]:
    log_dir = os.path.join(tempfile.gettempdir(), "study-app-ros-log")
    return {
        **os.environ,
        "ROS_DOMAIN_ID": str(domain_id),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        "ROS_LOG_DIR": log_dir,
        "PYTHONUNBUFFERED": "1",
    }


def pose_msg(msg_type: type, x_m: float, y_m: float, yaw_rad: float) -> Any:
    """A map-frame pose message (PoseStamped, PoseWithCovarianceStamped) as RViz sends it."""
    msg = msg_type()
    msg.header.frame_id = "map"
    pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
    pose.position.x, pose.position.y = x_m, y_m
    pose.orientation.z, pose.orientation.w = math.sin(yaw_rad / 2), math.cos(yaw_rad / 2)
    return msg


class RosProcess:
    """One ``study-app`` ROS command (or ``command``) in a subprocess; ``start`` waits for its
    ready line."""

    def __init__(
        self, args: list[str], *, domain_id: int, ready: str, command: list[str] | None = None
    ) -> None:
        self.command = study_app_command() if command is None else command
        self.args = args
        self.domain_id = domain_id
        self.ready = ready
        self.proc: subprocess.Popen[str] | None = None
        self.ready_line = ""
        self._final_log = ""
        self._log = tempfile.TemporaryFile(mode="a+")  # noqa: SIM115 - closed in stop()

    def start(self, timeout_s: float = 30.0) -> RosProcess:
        return self.launch().wait_ready(timeout_s)

    def launch(self) -> RosProcess:
        """Start the process without waiting for it (see ``start_all``)."""
        self.proc = subprocess.Popen(
            [*self.command, *self.args],
            stdout=subprocess.PIPE,
            stderr=self._log,
            text=True,
            env=ros_env(self.domain_id),
        )
        return self

    def wait_ready(self, timeout_s: float = 30.0) -> RosProcess:
        """Wait for the ready line of a launched process."""
        assert self.proc is not None and self.proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"{self.args[0]} exited: {self.log()}")
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.2)
            if ready:
                line = self.proc.stdout.readline()
                if self.ready in line:
                    self.ready_line = line
                    return self
        raise RuntimeError(f"{self.args[0]} did not get ready: {self.log()}")

    def log(self) -> str:
        if self._log.closed:
            return self._final_log
        self._log.seek(0)
        return self._log.read()

    def stop(self) -> str:
        """Stop with SIGTERM (kill after 10 s); return its stderr. Safe to call twice."""
        self.terminate()
        return self.reap()

    def terminate(self) -> None:
        """Send SIGTERM without waiting (see ``stop_all``)."""
        if not self._log.closed and self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)

    def reap(self) -> str:
        """Wait for a terminated process (kill after 10 s); return its stderr."""
        if self._log.closed:
            return self._final_log
        if self.proc is not None:
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        if self.proc is not None and self.proc.stdout is not None:
            self.proc.stdout.close()
        self._final_log = self.log()
        self._log.close()
        return self._final_log


def start_all(*processes: RosProcess, timeout_s: float = 30.0) -> None:
    """Launch the processes together, then wait for each one's ready line: the base and the
    controller each take 2-3 s to import rclpy and come up, and neither waits for the other
    (the controller gets ready without /odom). If one fails, the others are stopped."""
    try:
        for process in processes:
            process.launch()
        for process in processes:
            process.wait_ready(timeout_s)
    except BaseException:
        stop_all(*processes)
        raise


def stop_all(*processes: RosProcess) -> str:
    """SIGTERM to all, then wait for each: they shut down in parallel; their stderr, joined."""
    for process in processes:
        process.terminate()
    return "".join(process.reap() for process in processes)


class Probe:
    """An rclpy node in the test process, on the graph's domain, spinning in a thread."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        # discovery on the loopback only, like the processes (ros_env)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("study_app_test_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list[tuple[float, Any]]] = {}
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._running = True
        self._thread.start()

    def _spin(self) -> None:
        while self._running:
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down
                return

    def record(self, msg_type: Any, topic: str, qos: Any = 10) -> None:
        self.received.setdefault(topic, [])

        def keep(msg: Any) -> None:
            with self._lock:
                self.received[topic].append((time.monotonic(), msg))

        self.node.create_subscription(msg_type, topic, keep, qos)

    def messages(self, topic: str) -> list[tuple[float, Any]]:
        with self._lock:
            return list(self.received.get(topic, []))

    def publisher(self, msg_type: Any, topic: str) -> Any:
        return self.node.create_publisher(msg_type, topic, 10)

    def wait_for(self, check: Callable[[], bool], *, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not check():
            if time.monotonic() > deadline:
                raise AssertionError(f"{what}: not within {timeout_s} s")
            time.sleep(0.05)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


class RosGraph:
    """sim-base + controller (+ a probe) on one fresh domain."""

    def __init__(self, *, base_args: list[str] = (), robot_args: list[str] = ()) -> None:  # type: ignore[assignment]
        self.domain_id = fresh_domain_id()
        self.base = RosProcess(
            ["sim-base", "--ros2", *base_args], domain_id=self.domain_id, ready="sim-base ready"
        )
        self.robot = RosProcess(
            [
                "robot",
                "--ros2",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--ground-truth-topic",
                "/study_app/sim/people",
                *robot_args,
            ],
            domain_id=self.domain_id,
            ready="listening on ws://",
        )
        self.probe: Probe | None = None

    @property
    def url(self) -> str:
        import re

        match = re.search(r"ws://[\d.]+:\d+", self.robot.ready_line)
        assert match, self.robot.ready_line
        return match.group(0)

    def start(self) -> RosGraph:
        from std_msgs.msg import String

        start_all(self.base, self.robot)
        self.probe = Probe(self.domain_id)
        self.probe.record(String, "/study_app/state")
        self.probe.record(String, "/study_app/sim/people")
        # discovery over the loopback can take a few seconds: the controller has odometry
        # once it publishes its state
        self.probe.wait_for(
            lambda: bool(self.probe and self.probe.messages("/study_app/state")),
            timeout_s=30.0,
            what="the controller's first /study_app/state (it has /odom)",
        )
        return self

    def stop(self) -> str:
        if self.probe is not None:
            self.probe.close()
        return stop_all(self.robot, self.base)
