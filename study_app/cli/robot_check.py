"""``study-app robot-check ws://HOST:PORT``: is a robot controller fit for a study?"""

from __future__ import annotations

from pathlib import Path

import typer

from study_app.cli._common import EXIT_FAILURE, fail, print_json


def robot_check(
    url: str = typer.Argument(..., help="The robot controller's address, ws://HOST:PORT."),
    token: str | None = typer.Option(
        None,
        "--token",
        envvar="STUDY_APP_ROBOT_TOKEN",
        help="The shared secret the robot asks for in hello (as the app would send it).",
        show_default=False,
    ),
    rotation: bool = typer.Option(
        True, "--rotation/--no-rotation", help="The condition's rotation switch for the task."
    ),
    slide: bool = typer.Option(
        True, "--slide/--no-slide", help="The condition's slide switch for the task."
    ),
    settings: list[str] = typer.Option(
        [],
        "--set",
        metavar="KEY=VALUE",
        help=(
            "A parameter the condition overrides (revision 3), e.g. "
            "--set planner.cruise_speed_mps=0.4; repeat for more. Keys are the dotted fields "
            "of the [robot.*] tables; true/false, numbers and text are read as such."
        ),
        show_default=False,
    ),
    protocol: Path | None = typer.Option(
        None,
        "--protocol",
        help="Study protocol whose map the crossing is measured on (default: the paper's).",
    ),
    task_timeout_s: float = typer.Option(
        180.0, "--task-timeout", min=1.0, help="Seconds to wait for a task_done."
    ),
    as_json: bool = typer.Option(False, "--json", help="One JSON document on stdout."),
) -> None:
    """Check a robot controller against the robot protocol (docs/robot-protocol.md).

    Plays the study app's side: hello, resume, configure, go_to, one task's crossing (its
    telemetry validated and the crossing measured and checked as the app would), heartbeats
    throughout, a deliberate drop and resume, stop, bad messages, refused hellos. The robot
    drives: it goes to the task's place, runs one crossing in the left aisle and goes to the
    top of the right aisle and back. Prints a pass/fail table with the fix for each failure.
    Exit code 0 when every check passes, 1 when one fails, 2 for bad input.
    """
    import asyncio

    from study_app.protocol import ProtocolError, load_protocol
    from study_app.robot.link.conformance import CheckOptions, CheckResult, run_checks
    from study_app.robot.overrides import OverrideError
    from study_app.robot.types import ROTATION_KEY, SLIDE_KEY, Condition
    from study_app.robot.world import load_world
    from study_app.settings import get_settings

    if not url.startswith(("ws://", "wss://")):
        fail(f"the robot's address must start with ws:// or wss://, got {url!r}")
    path = protocol or get_settings().protocol_path
    try:
        section = load_protocol(path).protocol.robot
        world = load_world(section.map)
    except (ProtocolError, ValueError, OSError) as exc:
        fail(f"protocol {path}: {exc}")
    condition = Condition.from_switches(rotation=rotation, slide=slide)
    if settings:
        overrides = {**condition.override_map(), **dict(_setting(s) for s in settings)}
        label = ",".join(
            f"{k}={v}" for k, v in overrides.items() if k not in (ROTATION_KEY, SLIDE_KEY)
        )
        try:
            condition = Condition(f"{condition.label} + {label}", tuple(overrides.items()))
        except OverrideError as exc:
            fail(f"--set {exc}")
    options = CheckOptions(
        url=url,
        token=token or None,
        condition=condition,
        task_timeout_s=task_timeout_s,
        world=world,
        robot_radius_m=condition.params(section.params()).body.footprint_radius_m,
        params=section.params(),
    )

    def show(result: CheckResult) -> None:
        mark = "skip" if result.skipped else ("PASS" if result.passed else "FAIL")
        typer.echo(f"  {mark:4}  {result.name:<17} {result.detail}", err=as_json)
        if result.fix:
            typer.echo(f"{'':8}fix: {result.fix}", err=as_json)

    typer.echo(f"robot-check {url}", err=as_json)
    results = asyncio.run(run_checks(options, progress=show))
    failed = [r for r in results if not r.passed]
    summary = f"{len(results) - len(failed)} of {len(results)} checks passed"
    if as_json:
        print_json(
            {
                "url": url,
                "passed": not failed,
                "summary": summary,
                "checks": [r.to_dict() for r in results],
            }
        )
    else:
        typer.echo(summary)
    if failed:
        raise typer.Exit(EXIT_FAILURE)


def _setting(text: str) -> tuple[str, bool | int | float | str]:
    """``KEY=VALUE`` of --set: true/false, an integer, a number, else the text."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        fail(f"--set {text!r}: give KEY=VALUE, e.g. planner.cruise_speed_mps=0.4")
    raw = raw.strip()
    value: bool | int | float | str
    if raw in ("true", "false"):
        value = raw == "true"
    else:
        try:
            value = int(raw)
        except ValueError:
            try:
                value = float(raw)
            except ValueError:
                value = raw
    return key.strip(), value


def register(app: typer.Typer) -> None:
    app.command("robot-check")(robot_check)
