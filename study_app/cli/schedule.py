"""``study-app schedule``: the counterbalanced condition orders of the first N participants."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import typer

from study_app.cli._common import fail, print_json

BLIND_REFUSAL = (
    "the study is blind (STUDY_APP_BLIND_MODE): its schedule says which participant meets "
    "which condition when. An admin reveals it with --as-admin NAME (their password is asked "
    "for, the reveal is audited)"
)


def _study_seed(database_url: str) -> tuple[Any, int | None] | None:
    """The served study and its allocation seed, or None without a database or study."""
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import SQLAlchemyError
    from sqlmodel import Session

    from study_app.db import make_engine
    from study_app.services.studies import current_study

    url = make_url(database_url)
    if url.get_backend_name() == "sqlite" and not Path(url.database or "").is_file():
        return None  # no database file: nothing to read (and none made by asking)
    engine = make_engine(database_url)
    try:
        with Session(engine) as db:
            study = current_study(db=db)
            return (study, study.allocation_seed) if study is not None else None
    except SQLAlchemyError:
        return None
    finally:
        engine.dispose()


def _admin_says_so(database_url: str, name: str, *, password_stdin: bool, n: int) -> None:
    """Check that ``name`` is an active admin with that password; audit the reveal."""
    from sqlmodel import Session

    from study_app.db import make_engine
    from study_app.services import accounts, audit
    from study_app.services.studies import current_study

    if password_stdin:
        password = sys.stdin.readline().rstrip("\r\n")
    elif sys.stdin.isatty():
        password = typer.prompt(f"Password of {name}", hide_input=True)
    else:
        fail("no terminal to ask for the password; pipe it in with --password-stdin")
    engine = make_engine(database_url)
    try:
        with Session(engine) as db:
            user = accounts.authenticate(db=db, username=name, password=password)
            if user is None or not user.is_admin:
                fail(f"--as-admin: {name!r} is not an active admin with that password")
            study = current_study(db=db)
            assert study is not None
            audit.log(
                db,
                actor=name,
                action="schedule.reveal",
                about=study,
                details={"participants": n, "via": "cli"},
            )
            db.commit()
    finally:
        engine.dispose()


def schedule(
    participants: int = typer.Option(
        ..., "--participants", "-n", min=0, help="How many participants to schedule."
    ),
    protocol: Path | None = typer.Option(
        None,
        "--protocol",
        help="Protocol TOML: its scheme in turn, without a study's allocation (default: the "
        "study in STUDY_APP_DATABASE_URL, else the paper's protocol).",
    ),
    as_admin: str | None = typer.Option(
        None,
        "--as-admin",
        help="In a blind study: the admin who reveals the schedule.",
        metavar="NAME",
    ),
    password_stdin: bool = typer.Option(
        False, "--password-stdin", help="With --as-admin: read the password from standard input."
    ),
    as_json: bool = typer.Option(
        False,
        "--json",
        help='Print a JSON list, one {"participant": N, "group": {between factor: level}, '
        '"order": [condition label, ...]} per participant (1-based; group {} without between '
        "factors).",
    ),
) -> None:
    """Print each participant's group and order of conditions, as the study hands them out.

    A condition label is the factor=level pairs of the within factors joined by commas, in
    the protocol's order (rotation=on,slide=off). With the paper's protocol the scheme is a
    Williams balanced Latin square over its four conditions: every block of four participants
    sees every condition in every position, and every condition directly after every other
    once. Between factors put each participant in one group; a block is every group with
    every order once. A study hands the cells of each block out in a secret random
    permutation (its allocation seed), so the list is the study's own: the N-th participant
    enrolled (nobody excluded) gets the N-th line; --protocol FILE lists them in turn. In a
    blind study it is refused unless an admin reveals it (--as-admin NAME; audited).
    """
    from study_app.design import Design, ProtocolError, load_protocol, parse_protocol
    from study_app.settings import get_settings

    settings = get_settings()
    found = None if protocol is not None else _study_seed(settings.database_url)
    if found is not None:
        study, seed = found
        design = Design.from_protocol(parse_protocol(study.protocol_text).protocol)
        if settings.blind_mode:
            if as_admin is None:
                fail(BLIND_REFUSAL)
            _admin_says_so(
                settings.database_url, as_admin, password_stdin=password_stdin, n=participants
            )
    else:
        try:
            loaded = load_protocol(protocol or settings.protocol_path)
        except ProtocolError as exc:
            fail(str(exc))
        design, seed = Design.from_protocol(loaded.protocol), None
    assignments = design.assignments(participants, seed)
    if as_json:
        print_json(
            [
                {"participant": index, "group": a.group.as_dict(), "order": a.labels}
                for index, a in enumerate(assignments, start=1)
            ]
        )
        return
    for index, assignment in enumerate(assignments, start=1):
        group = f"[{assignment.group.label}]  " if assignment.group.levels else ""
        typer.echo(f"P{index:02d}  {group}" + "  ".join(assignment.labels))


def register(app: typer.Typer) -> None:
    app.command("schedule")(schedule)
