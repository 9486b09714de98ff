"""The condition as the ROS parameters ``rotation`` and ``slide`` of study_app_controller,
kept in step with the condition the app sets over the WebSocket link."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from typing import Any

import pytest

from study_app.robot.link.client import RemoteRobot
from study_app.robot.types import Condition
from tests.ros2._harness import RosGraph

pytestmark = [pytest.mark.ros2, pytest.mark.slow]

NODE = "/study_app_controller"


def _call(graph: RosGraph, srv_type: Any, name: str, request: Any) -> Any:
    assert graph.probe is not None
    client = graph.probe.node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=20.0), f"{name} not offered"
    future = client.call_async(request)
    graph.probe.wait_for(future.done, timeout_s=10.0, what=f"the reply of {name}")
    return future.result()


def _set(graph: RosGraph, **values: Any) -> list[Any]:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request()
    request.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    return list(_call(graph, SetParameters, f"{NODE}/set_parameters", request).results)


def _get(graph: RosGraph, *names: str) -> dict[str, Any]:
    from rcl_interfaces.srv import GetParameters

    request = GetParameters.Request()
    request.names = list(names)
    reply = _call(graph, GetParameters, f"{NODE}/get_parameters", request)
    return {n: v.bool_value for n, v in zip(names, reply.values, strict=True)}


def _state_condition(graph: RosGraph) -> dict[str, bool]:
    assert graph.probe is not None
    return dict(json.loads(graph.probe.messages("/study_app/state")[-1][1].data)["condition"])


def test_parameters_set_the_condition_and_follow_the_app(
    ros_graph: Callable[..., RosGraph],
) -> None:
    graph = ros_graph(base_args=["--no-person"])
    probe = graph.probe
    assert probe is not None
    assert _get(graph, "rotation", "slide") == {"rotation": True, "slide": True}

    results = _set(graph, rotation=False)
    assert results[0].successful, results[0].reason
    probe.wait_for(
        lambda: _state_condition(graph) == {"rotation": False, "slide": True},
        timeout_s=5.0,
        what="the state showing rotation off",
    )

    refused = _set(graph, rotation="yes")
    assert not refused[0].successful
    frames = _set(graph, map_frame="world")
    assert not frames[0].successful and "start-up" in frames[0].reason

    async def app_sets(condition: Condition) -> dict[str, Any]:
        robot = RemoteRobot(graph.url)
        await robot.connect()
        try:
            return await robot.configure(condition)
        finally:
            await robot.close()

    reply = asyncio.run(app_sets(Condition.from_switches(rotation=True, slide=False)))
    assert reply["ok"]
    probe.wait_for(
        lambda: _get(graph, "rotation", "slide") == {"rotation": True, "slide": False},
        timeout_s=5.0,
        what="the parameters following the app's condition",
    )
    probe.wait_for(
        lambda: _state_condition(graph) == {"rotation": True, "slide": False},
        timeout_s=5.0,
        what="the state showing the app's condition",
    )


def test_ros_args_form_and_param_over_params_file(
    ros_graph: Callable[..., RosGraph], tmp_path: Any
) -> None:
    """``--params-file`` first, ``--param`` over it, and ``--ros-args -p`` (the form ROS users
    type, given after the options) over both (issue 20)."""
    params = tmp_path / "controller.yaml"
    params.write_text(
        "study_app_controller:\n  ros__parameters:\n    rotation: true\n    slide: true\n",
        encoding="utf-8",
    )
    graph = ros_graph(
        base_args=["--no-person"],
        robot_args=[
            "--params-file",
            str(params),
            "--param",
            "rotation:=false",
            "--ros-args",
            "-p",
            "slide:=false",
        ],
    )
    assert _get(graph, "rotation", "slide") == {"rotation": False, "slide": False}
    assert graph.probe is not None
    graph.probe.wait_for(
        lambda: _state_condition(graph) == {"rotation": False, "slide": False},
        timeout_s=5.0,
        what="the state showing both overrides",
    )
