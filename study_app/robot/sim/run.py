"""One simulated task, start to end: the single entry point of every headless run.

``study-app simulate`` (with or without ``--scenario``), ``study-app sweep``, the benchmarks
and the tests all describe what to simulate as a :class:`SimRun` and call :func:`simulate`;
nothing outside :class:`~study_app.robot.sim.simulator.StoreSimulation` touches its
internals. A run is a pure function of its :class:`SimRun`: the same value gives the same
telemetry and metrics, bit for bit, in any process (what lets a sweep farm cells out).

Usage
-----
>>> from study_app.robot.sim.run import SimRun, simulate
>>> from study_app.robot.sim.pedestrian import PedestrianSpec
>>> from study_app.robot.types import Condition
>>> result = simulate(SimRun(condition=Condition.from_switches(rotation=True, slide=False),
...                          walker=PedestrianSpec(speed_mps=1.2, side="left"),
...                          seed=3, perception="model"))
>>> result.metrics.collision
False

Two kinds of people, as in the simulator: ``walker`` is the study's one scripted walker (the
crossing of ``study-app simulate``); ``people`` a scenario's ``[[people]]``, each with what
they were meant to do (``people_pass``: walks past the robot all the way), which the metrics
cannot read from the telemetry. :func:`scenario_run` builds the run of a scenario file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from study_app.robot.metrics import PersonExpectation, crossing_metrics
from study_app.robot.params import RobotParams
from study_app.robot.perception import SensorFaults
from study_app.robot.perception.evaluation import perception_accuracy
from study_app.robot.sim.base import BaseParams
from study_app.robot.sim.pedestrian import PedestrianSpec
from study_app.robot.sim.sensor_profile import SensorProfile
from study_app.robot.sim.sensors import PerceptionFrame
from study_app.robot.sim.simulator import PerceptionLevel, StoreSimulation
from study_app.robot.types import Condition, CrossingMetrics, Pose, TelemetrySample
from study_app.robot.world import World, load_world

if TYPE_CHECKING:
    from study_app.robot.sim.scenario import LoadedScenario, Scenario

__all__ = ["SimResult", "SimRun", "scenario_run", "simulate"]


@dataclass(frozen=True)
class SimRun:
    """What to simulate: where, which robot, which people, which seed.

    ``max_s``: the task's time limit in simulated seconds (``None``: the study task's 60 s,
    and the metrics do not judge "still waiting when time ran out"). ``initial_pose``
    re-initialises the localisation once the robot stands at the top of the aisle:
    ``"known"`` draws a fresh particle cloud around the true pose (the operator's pose
    estimate at the start of a study task), ``"unknown"`` starts it lost (lidar only);
    ``None`` keeps the cloud drawn when the robot was placed there (scenario files). The
    two known starts are kept apart so that earlier results stay bit-identical.
    ``record_perception`` keeps the scan points and particles of every tick (lidar).
    ``sensors`` makes the range finders, base and localisation honest
    (``sim/sensor_profile.py``; ``None``: nominal).
    """

    condition: Condition = field(default_factory=Condition)
    world: World | str | Path = "senft2020_store"
    aisle: str = "left"
    params: RobotParams = field(default_factory=RobotParams)
    seed: int = 0
    walker: PedestrianSpec | None = None
    people: tuple[PedestrianSpec, ...] = ()
    people_pass: tuple[bool, ...] = ()
    faults: SensorFaults | None = None
    perception: PerceptionLevel | None = None
    initial_pose: Literal["known", "unknown"] | None = "known"
    base: BaseParams | None = None
    sensors: SensorProfile | None = None
    max_s: float | None = None
    record_perception: bool = False

    def __post_init__(self) -> None:
        if self.walker is None and not self.people:
            raise ValueError("a run needs at least one person (walker or people)")
        if len(self.people_pass) != len(self.people):
            raise ValueError(
                f"people_pass gives {len(self.people_pass)} expectations for "
                f"{len(self.people)} people"
            )
        if self.initial_pose not in ("known", "unknown", None):
            raise ValueError(
                f"initial_pose must be 'known', 'unknown' or None, got {self.initial_pose!r}"
            )

    @property
    def robot_params(self) -> RobotParams:
        """The robot's parameters in this run: ``params`` with the condition's overrides."""
        return self.condition.params(self.params)

    @property
    def level(self) -> PerceptionLevel:
        """The perception the run uses (``perception`` or the parameters' default)."""
        return self.perception or self.robot_params.perception.level


@dataclass(frozen=True)
class SimResult:
    """One simulated task: its telemetry, its metrics, and the world it ran in."""

    run: SimRun
    world: World
    samples: list[TelemetrySample]
    metrics: CrossingMetrics
    perception_frames: tuple[PerceptionFrame, ...] = ()

    def report(self) -> dict[str, Any]:
        """What ``study-app simulate --json`` prints for a crossing: the metrics, the
        perception level, and with LiDAR perception its accuracy (``localisation_converged_s``
        only for a robot that started lost). ``metric_rows.metric_row`` flattens it."""
        report = self.metrics.to_dict()
        level = self.run.level
        report["perception"] = level
        if level == "lidar":
            accuracy = perception_accuracy(self.samples, world=self.world).to_dict()
            if self.run.initial_pose != "unknown":
                accuracy.pop("localisation_converged_s")
            report.update(accuracy)
        return report


def _top_of_aisle(world: World, aisle: str) -> Pose:
    """Where the robot waits: the map's ``top_of_<aisle>_aisle``, else 0.4 m before it."""
    lane = world.aisle(aisle)
    name = f"top_of_{lane.name}_aisle"
    if name in world.place_names:
        return world.place(name).pose
    x, y = lane.from_frame(-0.4, 0.0)
    return Pose(x, y, lane.heading_rad)


def simulate(run: SimRun) -> SimResult:
    """Simulate one task: the robot from the top of ``run.aisle`` to its bottom, the people
    as given; headless and deterministic for ``run.seed``."""
    world = run.world if isinstance(run.world, World) else load_world(run.world)
    # the condition's overrides reach the whole robot (body and sensors too), not only the
    # controller that set_condition switches
    params = run.robot_params
    sim = StoreSimulation(
        world=world,
        params=params,
        seed=run.seed,
        perception=run.perception,
        record_perception=run.record_perception,
        base=run.base,
        sensors=run.sensors,
    )
    start = _top_of_aisle(world, run.aisle)
    sim.place_robot_at(start)
    if run.initial_pose is not None and sim.lidar is not None:
        sim.lidar.place(sim.robot_pose, known=run.initial_pose == "known")
    sim.set_condition(run.condition)
    sim.start_task(
        aisle=run.aisle,
        pedestrian=run.walker,
        people=run.people,
        faults=run.faults,
        timeout_s=run.max_s,
    )
    samples = sim.run_task(max_s=None if run.max_s is None else run.max_s + 1.0)
    # what each person meant to do, in the simulator's order (the walker first, who always
    # passes); a walker alone keeps the study's one-person metrics (no ``people`` list)
    expectations = []
    if run.people:
        passes = ((True,) if run.walker is not None else ()) + run.people_pass
        expectations = [
            PersonExpectation(passes=passing, alone_s=person.free_walk_time_s())
            for passing, person in zip(passes, sim.pedestrians, strict=True)
        ]
    metrics = crossing_metrics(
        samples,
        world=world,
        aisle=run.aisle,
        condition=run.condition,
        robot_radius_m=params.body.footprint_radius_m,
        people=expectations,
        max_s=run.max_s,
        rotation_angle_deg=params.planner.rotation_angle_deg,
        rotation_enabled=params.planner.rotation_enabled,
    )
    frames = () if sim.lidar is None else tuple(sim.lidar.frames)
    return SimResult(
        run=run, world=world, samples=samples, metrics=metrics, perception_frames=frames
    )


def scenario_run(
    loaded: LoadedScenario | Scenario,
    *,
    world: World | None = None,
    params: RobotParams | None = None,
) -> SimRun:
    """The run of a scenario file: its map, aisle, condition, seed, people and robot.

    ``world`` (default: the scenario's, loaded) saves loading the map again; ``params``
    (default: the scenario's ``[robot]``) overrides the robot parameters.
    """
    from study_app.robot.sim.scenario import LoadedScenario, scenario_world

    if not isinstance(loaded, LoadedScenario):
        loaded = LoadedScenario(loaded, "<scenario>", None)
    scenario = loaded.scenario
    return SimRun(
        condition=scenario.condition,
        world=world or scenario_world(loaded),
        aisle=scenario.aisle,
        params=params or scenario.robot,
        seed=scenario.seed,
        people=tuple(p.pedestrian_spec() for p in scenario.people),
        people_pass=tuple(p.passes_the_robot for p in scenario.people),
        perception=scenario.perception,
        initial_pose=None,
        base=scenario.base,
        sensors=scenario.sensors,
        max_s=scenario.max_s,
    )
