"""Run the Alembic migrations from code (the CLI, the app's start-up and the tests use this)."""

from __future__ import annotations

from alembic import command
from alembic.config import Config

from study_app.resources import migrations_dir


def alembic_config(database_url: str) -> Config:
    """Alembic's configuration for ``database_url``, with the shipped migrations (inside the
    installed package, or the repository's ``migrations/``); no alembic.ini needed."""
    config = Config()
    config.set_main_option("script_location", str(migrations_dir()))
    config.set_main_option("path_separator", "os")
    # ConfigParser would read '%' in a password as interpolation.
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    return config


def upgrade(database_url: str, revision: str = "head") -> None:
    """Bring the database at ``database_url`` up to ``revision``."""
    command.upgrade(alembic_config(database_url), revision)


def current_heads(database_url: str) -> tuple[str, ...]:
    """The migration heads of the scripts (one, unless two branches were written at once)."""
    from alembic.script import ScriptDirectory

    return tuple(ScriptDirectory.from_config(alembic_config(database_url)).get_heads())
