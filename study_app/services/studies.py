"""Studies: load a protocol into the database, find the current study, read its protocol back."""

from __future__ import annotations

import secrets
from functools import lru_cache

from sqlmodel import Session, col, select

from study_app.design.design import Design
from study_app.design.protocol import LoadedProtocol, Protocol, parse_protocol
from study_app.models import Study
from study_app.services import audit


class StudyConflictError(ValueError):
    """A study of that name exists with a different protocol."""


def ensure_study(*, db: Session, loaded: LoadedProtocol, actor: str = "system") -> Study:
    """The study of ``loaded``'s name, created from it if missing.

    A study's protocol never changes under its data: loading a different text under an
    existing name is refused.
    """
    name = loaded.protocol.study.name
    existing = db.exec(select(Study).where(Study.name == name)).first()
    if existing is not None:
        if existing.protocol_sha256 != loaded.sha256:
            raise StudyConflictError(
                f"study '{name}' already exists with protocol {existing.protocol_sha256[:12]}; "
                f"{loaded.source} has {loaded.sha256[:12]}. Give the new protocol another "
                "study.name instead of changing a running study."
            )
        return existing
    study = Study(
        name=name,
        title=loaded.protocol.study.title,
        protocol_text=loaded.text,
        protocol_sha256=loaded.sha256,
        protocol_source=loaded.source,
        allocation_seed=secrets.randbits(62),
    )
    db.add(study)
    db.flush()
    audit.log(
        db,
        actor=actor,
        action="study.create",
        about=study,
        details={"protocol_sha256": loaded.sha256, "source": loaded.source},
    )
    return study


def current_study(*, db: Session) -> Study | None:
    """The study the app serves: the most recently created one."""
    return db.exec(select(Study).order_by(col(Study.id).desc())).first()


@lru_cache(maxsize=32)
def _parse_cached(text: str) -> LoadedProtocol:
    return parse_protocol(text, source="database")


def protocol_of(study: Study) -> Protocol:
    """The validated protocol stored with ``study`` (parsed once per distinct text)."""
    return protocol_of_text(study.protocol_text)


def protocol_of_text(text: str) -> Protocol:
    """The validated protocol of a stored protocol text (parsed once per distinct text)."""
    return _parse_cached(text).protocol


def design_of(study: Study) -> Design:
    """Conditions and counterbalancing orders of ``study``'s protocol."""
    return Design.from_protocol(protocol_of(study))
