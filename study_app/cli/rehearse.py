"""``study-app rehearse``: run the whole study with simulated participants and robot."""

from __future__ import annotations

import secrets
import sys
import time
from pathlib import Path
from typing import Any

import typer

from study_app.cli._common import fail, print_json


class Progress:
    """The rehearsal's progress on stderr: a bar with participants done and the time left on a
    terminal, one line per completed participant (with the time left) in a log."""

    def __init__(self, participants: int, sessions_per_participant: int) -> None:
        self.participants = participants
        self.per_participant = sessions_per_participant
        self.sessions = 0
        self.started = time.monotonic()
        self._bar: Any = None

    def __enter__(self) -> Progress:
        if sys.stderr.isatty():
            self._bar = typer.progressbar(
                length=self.participants * self.per_participant,
                label="rehearsal",
                file=sys.stderr,
                show_eta=True,
                item_show_func=lambda _item: self._words(),
            ).__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(*exc)

    def _words(self) -> str:
        return f"{self.sessions // self.per_participant} of {self.participants} participants"

    def left_s(self) -> float:
        total = self.participants * self.per_participant
        elapsed = time.monotonic() - self.started
        return elapsed / max(1, self.sessions) * max(0, total - self.sessions)

    def session_done(self, code: str, position: int) -> None:
        self.sessions += 1
        if self._bar is not None:
            self._bar.update(1, code)
        elif position == self.per_participant:
            typer.echo(
                f"rehearsal: {self._words()} done ({code}), about {self.left_s():.0f} s left",
                err=True,
            )


class _Clock:
    """Wall and CPU seconds of the rehearsal's phases, for ``--json`` (the benchmark reads
    them): CPU of this process (the app, its simulated robot and the simulated participants)
    and of the child processes it waited for."""

    def __init__(self) -> None:
        self._started_s = time.perf_counter()
        self._last_s = self._started_s
        self._phases: dict[str, float] = {}

    def lap(self, phase: str) -> None:
        now = time.perf_counter()
        self._phases[f"{phase}_wall_s"] = round(now - self._last_s, 3)
        self._last_s = now

    def summary(self) -> dict[str, float]:
        import resource

        own = resource.getrusage(resource.RUSAGE_SELF)
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        return {
            "wall_s": round(time.perf_counter() - self._started_s, 3),
            **self._phases,
            "cpu_s": round(own.ru_utime + own.ru_stime, 3),
            "children_cpu_s": round(children.ru_utime + children.ru_stime, 3),
        }


def _scores_table(scores: Any) -> str:
    table = scores.pivot_table(index="condition", columns="measure", values="score", aggfunc="mean")
    return str(table.round(2))


def rehearse_command(
    participants: int = typer.Option(
        24, "--participants", "-n", min=1, help="Participants to complete (exclusions replaced)."
    ),
    seed: int = typer.Option(1, help="Seed of everything random: walking, faults, answers."),
    sensor_fault: float = typer.Option(
        0.0,
        "--sensor-fault",
        min=0.0,
        max=1.0,
        help="Share of participants whose sensors fail in one task (the paper lost 2 of 25).",
    ),
    effects_scale: float = typer.Option(
        1.0,
        "--effects-scale",
        min=0.0,
        help="Multiply the paper's effect sizes (0 = no effect at all, a null rehearsal).",
    ),
    same_side: float = typer.Option(
        0.1,
        "--same-side",
        min=0.0,
        max=1.0,
        help="Chance a simulated person walks on the robot's side and makes it wait.",
    ),
    out: Path = typer.Option(
        Path("rehearsal"), "--out", help="Folder for the rehearsal database and its report."
    ),
    fresh: bool = typer.Option(False, "--fresh", help="Delete an earlier rehearsal in --out."),
    protocol: Path | None = typer.Option(
        None,
        "--protocol",
        help="Protocol TOML of the study to rehearse: its factors, conditions, groups and "
        "orders (default: STUDY_APP_PROTOCOL_PATH, else the paper's senft2020).",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the outcome as one JSON object."),
    perception: str = typer.Option(
        "model",
        "--perception",
        help="Sensing of the simulated robot: 'model' (default: truth plus noise, ~15x faster "
        "than lidar; 24 participants took 78 s, 81 s of CPU, on a quiet 2-core machine, median "
        "of 3 runs at load 1.3; it runs on one core, so under others' load its wall time "
        "grows (184 s at load 6-12); 2 took 18 s of CPU; benchmarks/bench_rehearsal.py), "
        "'lidar' (simulated LiDAR through the real pipeline) or 'ground_truth'.",
    ),
) -> None:
    """Rehearse a study before recruiting anyone.

    Starts the app on a fresh database in --out with the simulated robot running as fast as
    the CPU allows, then simulated participants are enrolled and run through every session over
    the same HTTP API the dashboard and the tablet pages use: the robot is commanded with each
    session's condition, crosses a simulated person in every task, the telemetry is checked,
    the questionnaire is answered from a response model with the paper's effect sizes (scaled
    by --effects-scale), interview notes are written. Participants whose sensors fail
    (--sensor-fault) are excluded and replaced, like the paper's two. Ends with the analysis.
    """
    import httpx
    from sqlmodel import Session

    from study_app.db import make_engine
    from study_app.design import ProtocolError, load_protocol
    from study_app.questionnaires.instruments import select_items
    from study_app.rehearsal.response_model import ResponseModel
    from study_app.rehearsal.runner import RehearsalConfig, RehearsalError, StudyApi, rehearse
    from study_app.rehearsal.server import serve_in_background
    from study_app.services import accounts
    from study_app.services.bootstrap import prepare_database
    from study_app.services.dataset import load_study_dataset
    from study_app.settings import Settings, get_settings

    if perception not in ("lidar", "model", "ground_truth"):
        fail(f"--perception must be lidar, model or ground_truth, got {perception!r}")
    protocol_path = protocol or get_settings().protocol_path
    try:
        loaded = load_protocol(protocol_path)
    except ProtocolError as exc:
        fail(str(exc))
    database = out / "rehearsal.db"
    if database.exists():
        if not fresh:
            fail(f"{database} exists from an earlier rehearsal; pass --fresh to replace it")
        for suffix in ("", "-wal", "-shm"):
            Path(f"{database}{suffix}").unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    url = f"sqlite:///{database.resolve()}"
    study = prepare_database(database_url=url, protocol_path=protocol_path)
    password = secrets.token_urlsafe(16)
    engine = make_engine(url)
    with Session(engine) as db:
        accounts.create_user(db=db, username="rehearsal", password=password, role="experimenter")
        db.commit()

    measures = loaded.protocol.measures
    items = [
        (item.id, item.subscale, item.reverse_keyed)
        for choice in loaded.protocol.questionnaire.instruments
        for item in select_items(instruments=[choice.id], subscales=list(choice.subscales))
    ]
    config = RehearsalConfig(
        participants=participants,
        seed=seed,
        sensor_fault_rate=sensor_fault,
        same_side_probability=same_side,
        response_model=ResponseModel.from_eta_p2().scaled(effects_scale),
    )
    # A rehearsal's database is a scratch file: its commits need not wait for the disk (~100
    # commits a participant, ~3 ms each on this machine's disk).
    settings = Settings(database_url=url, protocol_path=protocol_path, sqlite_synchronous="normal")
    from study_app.design import Design

    sessions_per_participant = len(Design.from_protocol(loaded.protocol).conditions)
    clock = _Clock()
    try:
        with (
            serve_in_background(settings, perception_level=perception) as base_url,
            httpx.Client(base_url=base_url, timeout=180.0) as client,
            Progress(participants, sessions_per_participant) as progress,
        ):
            api = StudyApi(client)
            api.login(username="rehearsal", password=password)
            outcome = rehearse(
                api,
                config=config,
                items=items,
                scale_points=loaded.protocol.questionnaire.scale_points,
                on_session_done=progress.session_done,
            )
    except RehearsalError as exc:
        fail(f"rehearsal stopped: {exc}", code=1)

    clock.lap("sessions")
    with Session(engine) as db:
        assert study.id is not None
        dataset = load_study_dataset(db=db, study_id=study.id)
    engine.dispose()
    summary: dict[str, Any] = {
        "database": url,
        "completed": outcome.completed,
        "excluded": [{"participant": c, "reason": r} for c, r in outcome.excluded],
        "tasks_run": outcome.tasks_run,
        "tasks_flagged": outcome.tasks_flagged,
        "measures": list(measures),
        "protocol_sha256": study.protocol_sha256,
        "robot_perception": perception,
    }
    try:
        summary["analysis"] = _analyse(dataset, protocol=loaded.protocol, out=out, quiet=as_json)
    except ValueError as exc:  # e.g. a one-participant smoke test: no ANOVA possible
        summary["analysis"] = None
        summary["analysis_skipped"] = str(exc)
        typer.echo(f"study-app: analysis skipped: {exc}", err=True)
    clock.lap("analysis")
    summary["timing"] = clock.summary()
    if as_json:
        print_json(summary)
        return
    typer.echo(
        f"rehearsal: {len(outcome.completed)} completed, {len(outcome.excluded)} excluded, "
        f"{outcome.tasks_run} crossings ({outcome.tasks_flagged} flagged); database {database}"
    )
    typer.echo(f"robot perception: {perception}")
    for code, reason in outcome.excluded:
        typer.echo(f"  excluded {code}: {reason}")
    typer.echo("\nmean score per condition:\n" + _scores_table(dataset.scores))
    typer.echo(
        "\nbrowse it on the dashboard: "
        f"STUDY_APP_DATABASE_URL={url} study-app user add NAME --role analyst, then "
        f"STUDY_APP_DATABASE_URL={url} study-app serve"
    )


def _analyse(dataset: Any, *, protocol: Any, out: Path, quiet: bool) -> dict[str, Any]:
    """The ANOVA of the rehearsal for the protocol's design, and the report in ``out``."""
    from analysis.design_spec import design_from_protocol

    design = design_from_protocol(protocol)
    two_levels = all(len(levels) == 2 for levels in design.within.values())
    if not (design.is_paper_like() and two_levels):
        return _design_analysis(dataset, design, out=out, quiet=quiet)
    # The paper's 2 x 2 (any within-only design of two-level factors) keeps its analysis;
    # k-level factors go to the general ANOVA, whose sphericity figures are null (not an
    # error) when a short rehearsal has too few participants for them.
    from analysis.anova import rm_anova_by_measure

    results = rm_anova_by_measure(dataset.scores, within=dataset.factor_names)
    payload: dict[str, Any] = {}
    for record in results.to_dict(orient="records"):
        payload.setdefault(str(record["measure"]), {})[str(record["effect"])] = {
            key: record[key] for key in ("F", "df1", "df2", "p", "eta_p2") if key in record
        }
    try:
        from analysis.report import write_report
    except ImportError:
        return payload
    paths = write_report(dataset, out_dir=out / "report")
    if not quiet:
        html = next((path for path in paths.values() if str(path).endswith(".html")), None)
        typer.echo(f"report: {html or out / 'report'}")
    return payload


def _design_analysis(dataset: Any, design: Any, *, out: Path, quiet: bool) -> dict[str, Any]:
    """Any other design: the repeated-measures / mixed ANOVA as ``analyze --protocol`` gives
    it (afex's effects, sphericity corrections, Holm pairs) and its report."""
    from analysis.design_report import save_design_report
    from analysis.design_results import analyse_design
    from study_app.cli._analyze_design import design_json

    if dataset.scores["participant"].nunique() < 2:
        raise ValueError("fewer than two participants: no ANOVA possible")
    results = analyse_design(dataset, design)
    payload = design_json(results)
    paths = save_design_report(results, dataset, out_dir=out / "report", payload=payload)
    if not quiet:
        typer.echo(f"report: {paths[0]}")
    return payload


def register(app: typer.Typer) -> None:
    app.command("rehearse")(rehearse_command)
