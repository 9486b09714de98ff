"""``study-app protocol``: check a study protocol before running it, print its schema."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from study_app.cli._common import fail, print_json

protocol_app = typer.Typer(
    help="Check a study protocol file, or print the schema every protocol follows.",
    no_args_is_help=True,
)


def _summary(path: Path) -> dict[str, Any]:
    from study_app.design import Design, ProtocolError, load_protocol

    try:
        loaded = load_protocol(path)
    except ProtocolError as exc:
        fail(str(exc))
    protocol = loaded.protocol
    design = Design.from_protocol(protocol)
    return {
        "file": str(path),
        "sha256": loaded.sha256,
        "study": protocol.study.name,
        "title": protocol.study.title,
        "target_n": protocol.study.target_n,
        "factors": {f.id: list(f.levels) for f in protocol.factors},
        "design": [
            {"id": f.id, "kind": f.kind, "levels": list(f.levels), "robot": f.robot}
            for f in protocol.factors
        ],
        "conditions": {c.label: c.as_dict() for c in design.conditions},
        "condition_overrides": {c.label: c.overrides_dict() for c in design.conditions},
        "groups": [
            {"label": g.label, "levels": g.as_dict(), "overrides": g.overrides_dict()}
            for g in design.groups
            if g.levels
        ],
        "counterbalancing": protocol.counterbalancing.scheme,
        "orders": [[design.conditions[i].label for i in order] for order in design.orders],
        "balanced_block": design.n_cells,
        "tasks": [
            {"number": t.number, "aisle": t.aisle, "robot_waits_at": t.robot_waits_at}
            for t in protocol.session.tasks
        ],
        "measures": list(protocol.measures),
        "scale_points": protocol.questionnaire.scale_points,
        "predictions": [
            {"id": p.id, "dv": p.dv, "effect": p.effect, "direction": p.direction}
            for p in protocol.predictions
        ],
        "robot_map": protocol.robot.map,
    }


def _overrides_text(overrides: dict[str, Any]) -> str:
    return ", ".join(f"{key} = {value}" for key, value in overrides.items()) or "(protocol values)"


@protocol_app.command("check")
def check_command(
    path: Path = typer.Argument(..., help="The protocol TOML file to check."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as one JSON object."),
) -> None:
    """Validate a protocol: keys, types, factors and what each level sets on the robot.

    Checks every key and type, each factor's [factors.robot] overrides against the robot's
    parameter models (an unknown parameter or a bad value is named with its line), that no
    two factors set the same parameter, the aisles and places of the map, the subscales and
    the predictions. Exit code 0 and a summary of the design (factors, conditions with their
    overrides, groups of the between factors, orders) when it is usable; 2 and every problem
    when it is not. Nothing is written anywhere.
    """
    summary = _summary(path)
    if as_json:
        print_json(summary)
        return
    n_orders = len(summary["orders"])
    typer.echo(f"{summary['file']}: ok (sha256 {summary['sha256'][:12]})")
    typer.echo(
        f"  study      {summary['study']} - {summary['title']} (target N {summary['target_n']})"
    )
    for factor in summary["design"]:
        typer.echo(f"  factor     {factor['id']} ({factor['kind']}): {', '.join(factor['levels'])}")
    typer.echo(f"  conditions {len(summary['conditions'])} (one session each):")
    for label, overrides in summary["condition_overrides"].items():
        typer.echo(f"             {label}: {_overrides_text(overrides)}")
    if summary["groups"]:
        typer.echo(f"  groups     {len(summary['groups'])} (one per participant):")
        for group in summary["groups"]:
            typer.echo(f"             {group['label']}: {_overrides_text(group['overrides'])}")
    typer.echo(f"  orders     {summary['counterbalancing']}, {n_orders} orders:")
    for index, order in enumerate(summary["orders"], start=1):
        typer.echo(f"             {index}: {' -> '.join(order)}")
    tasks = ", ".join(f"{t['number']}: {t['aisle']} aisle" for t in summary["tasks"])
    typer.echo(f"  tasks      {tasks}")
    typer.echo(f"  measures   {', '.join(summary['measures'])} ({summary['scale_points']} points)")
    block = summary["balanced_block"]
    if summary["target_n"] % block:
        what = f"{n_orders} orders" + (
            f" x {len(summary['groups'])} groups" if summary["groups"] else ""
        )
        typer.echo(
            f"  note       target N {summary['target_n']} is not a multiple of the {what} "
            f"({block}): they will not be used equally often",
            err=True,
        )


@protocol_app.command("schema")
def schema_command() -> None:
    """Print the JSON Schema of protocol files (every key, its type, default and unit)."""
    from study_app.design.protocol import Protocol

    print_json(Protocol.model_json_schema())


def register(app: typer.Typer) -> None:
    app.add_typer(protocol_app, name="protocol")
