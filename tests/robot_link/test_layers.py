"""The robot package's layers (docs/architecture.md): the command controller and the backend
seam know nothing of the simulator, so a lab's robot (and the ROS 2 node) runs them without it."""

from __future__ import annotations

import subprocess
import sys


def _loaded_after(imports: str, prefix: str) -> list[str]:
    code = (
        "import sys\n"
        f"{imports}\n"
        f"print('\\n'.join(sorted(m for m in sys.modules if m.startswith({prefix!r}))))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    return result.stdout.split()


def test_the_command_controller_and_the_ros2_backend_load_without_the_simulator() -> None:
    loaded = _loaded_after(
        "import study_app.robot.backend, study_app.robot.link.command_controller\n"
        "import study_app.robot.link.server, study_app.robot.ros2.controller",
        "study_app.robot.sim",
    )
    assert loaded == []


def test_the_in_process_transport_is_what_brings_the_simulator_in() -> None:
    """The check above can fail: building the simulated robot does load ``sim``."""
    loaded = _loaded_after(
        "from study_app.robot.link.transports.in_process import simulated_controller\n"
        "from study_app.robot.params import RobotParams\n"
        "from study_app.robot.world import load_world\n"
        "simulated_controller(world=load_world('senft2020_store'), params=RobotParams())",
        "study_app.robot.sim",
    )
    assert "study_app.robot.sim.simulator" in loaded
