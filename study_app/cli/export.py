"""``study-app export``: the study's data for SPSS, JASP, jamovi and R, with a codebook."""

from __future__ import annotations

from pathlib import Path

import typer

from study_app.cli._common import EXIT_FAILURE, fail, print_json
from study_app.cli.analyze import (
    MEASURE_HELP,
    SCALE_HELP,
    STRICT_HELP,
    help_text,
    load_dataset,
    parse_factor_options,
)


def export_command(
    out: Path = typer.Option(
        ..., "--out", "-o", help="Folder to write the files into.", metavar="DIR"
    ),
    input_path: Path | None = typer.Option(
        None,
        "--input",
        "-i",
        help="CSV with participant, rotation, slide and one column per dependent variable "
        "(one row per participant and condition). Without it, the study in the database.",
    ),
    factor: list[str] | None = typer.Option(
        None,
        "--factor",
        help="Within factor of the CSV and its levels, NAME=LEVEL1,LEVEL2[,...]; repeat per "
        "factor (default: rotation=off,on and slide=off,on).",
    ),
    database_url: str | None = typer.Option(
        None, "--database", help="Database URL (default: STUDY_APP_DATABASE_URL)."
    ),
    study_id: int | None = typer.Option(
        None, "--study-id", help="Study to export (default: the current study)."
    ),
    as_json: bool = typer.Option(
        False, "--json", help='Print {"out": DIR, "files": {name: path}} as one JSON object.'
    ),
    mcap: bool = typer.Option(
        False,
        "--mcap",
        help="Also write each task's telemetry as DIR/mcap/*.mcap (ros2 bag play, Foxglove); "
        "needs the database.",
    ),
    mcap_encoding: str = typer.Option(
        "ros2",
        "--mcap-encoding",
        help="Messages of the --mcap files: ros2 (ROS 2 messages, CDR: ros2 bag play, RViz, "
        "Foxglove) or json (JSON messages: Foxglove, any JSON reader).",
        metavar="ros2|json",
    ),
    strict: bool = typer.Option(False, "--strict", help=STRICT_HELP),
    scale_points: int = typer.Option(7, "--scale-points", min=0, max=1000, help=SCALE_HELP),
    measure: list[str] | None = typer.Option(None, "--measure", help=MEASURE_HELP, metavar="NAME"),
) -> None:
    """Export the scores and every other table of the study, with a codebook.

    Writes scores_long.csv (participant x condition x measure), scores_wide.csv and
    scores_wide.sav (one row per participant: order group, condition order, age and gender where
    the study knows them, each condition's session position, then one column per measure x
    condition, as SPSS, JASP and jamovi want for a repeated-measures ANOVA; the .sav with
    variable labels and measurement levels),
    scores_by_condition.csv/.sav (factors coded 1..k with value labels), items.csv and
    items_wide.sav (item-level answers), crossings.csv (telemetry metrics per crossing),
    notes.csv (interview notes), excluded.csv, and codebook.json/.md (every variable, item
    texts, scale points, condition labels, the protocol hash).
    """
    from analysis.exports import export_dataset

    if mcap and input_path is not None:
        fail("--mcap exports the telemetry stored in the database; it cannot come with --input")
    if mcap_encoding not in ("ros2", "json"):
        fail(f"--mcap-encoding must be ros2 or json, not {mcap_encoding!r}")
    dataset, _ = load_dataset(
        input_path=input_path,
        factors=parse_factor_options(factor),
        database_url=database_url,
        study_id=study_id,
        strict=strict,
        scale_points=scale_points,
        measures=measure,
    )
    from study_app.services import manifest

    try:
        written = export_dataset(dataset, out)
        # Checksums and the protocol hash beside the files (SHA256SUMS, manifest.json).
        manifest.write(out, kind="export", protocol_sha256=dataset.protocol_hash)
    except OSError as exc:
        fail(f"cannot write to {out}: {exc}", code=EXIT_FAILURE)
    except Exception as exc:  # noqa: BLE001 - a clear message at the edge, never a traceback
        fail(f"cannot export {dataset.source}: {type(exc).__name__}: {exc}", code=EXIT_FAILURE)
    if mcap:
        from study_app.cli._mcap import export_task_mcaps

        for name, _summary in export_task_mcaps(
            out=out, database_url=database_url, study_id=study_id, encoding=mcap_encoding
        ):
            written[f"mcap/{name}"] = out / "mcap" / name
    if as_json:
        print_json({"out": str(out), "files": {name: str(path) for name, path in written.items()}})
        return
    for name in written:
        typer.echo(f"{out / name}")
    typer.echo(
        f"{len(written)} files from {dataset.source} (protocol {dataset.protocol_hash[:19]}...)",
        err=True,
    )


def register(app: typer.Typer) -> None:
    app.command("export", help=help_text(export_command.__doc__))(export_command)
