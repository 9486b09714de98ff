"""Application settings, read from ``STUDY_APP_*`` environment variables (or a ``.env`` file)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from study_app.resources import protocol_file

PACKAGE_DIR = Path(__file__).resolve().parent
PROJECT_DIR = PACKAGE_DIR.parent
# Shipped inside the wheel, or the repository's protocols/ (study_app.resources).
DEFAULT_PROTOCOL_PATH = protocol_file("senft2020.toml")


class Settings(BaseSettings):
    """Everything the app reads from its environment; one instance per process."""

    model_config = SettingsConfigDict(
        env_prefix="STUDY_APP_", env_file=".env", env_file_encoding="utf-8", extra="ignore"
    )

    database_url: str = Field(
        "sqlite:///./study.db",
        description="SQLAlchemy URL; SQLite by default, postgresql+psycopg://... for shared labs",
    )
    protocol_path: Path = Field(
        DEFAULT_PROTOCOL_PATH, description="protocol loaded when the database has no study yet"
    )
    secret_key: str | None = Field(
        None,
        description=(
            "signs the experimenters' session cookies; unset = a random key generated on the "
            "first start and kept in secret_key_file (mode 0600); known defaults are refused"
        ),
    )
    secret_key_file: Path | None = Field(
        None,
        description=(
            "where the generated key is kept; default beside a SQLite database, else "
            "$XDG_STATE_HOME/study-app/"
        ),
    )
    robot_url: str | None = Field(
        None,
        description="ws://host:port of a remote robot controller; unset = in-process simulator",
    )
    robot_token: str | None = Field(
        None,
        description=(
            "shared secret sent in the robot protocol's hello (the robot's --token); unset = "
            "none, and the robot then only serves clients on its own machine"
        ),
    )
    blind_mode: bool = Field(
        False,
        description=(
            "hide the conditions from every experimenter (double-blind study); the dashboard's "
            "per-login switch can then not turn it off"
        ),
    )
    robot_speed: Literal["realtime", "fast"] = Field(
        "realtime",
        description=(
            "the in-process simulated robot: 'realtime' (10 Hz wall clock, for the live view) "
            "or 'fast' (as fast as the CPU allows, for demos and load tests)"
        ),
    )
    workers: int = Field(
        1,
        ge=1,
        le=32,
        description=(
            "uvicorn worker processes of 'study-app serve'; more than one needs PostgreSQL "
            "and a remote robot (STUDY_APP_ROBOT_URL), see docs/architecture.md"
        ),
    )
    db_pool_size: int = Field(
        20,
        ge=1,
        le=200,
        description="database connections each worker keeps open (PostgreSQL; SQLite too)",
    )
    sqlite_synchronous: Literal["full", "normal"] = Field(
        "full",
        description="SQLite only: 'full' (default) waits for the disk at every commit; "
        "'normal' does not (a power cut may lose the last commits, never corrupts the file): "
        "for throwaway databases such as a rehearsal's, where the waits took ~3 ms a commit",
    )
    host: str = "127.0.0.1"
    port: int = 8000
    public_base_url: str | None = Field(
        None,
        description="base URL participants' tablets reach (for questionnaire links and QR codes)",
    )
    allowed_hosts: list[str] = Field(
        default_factory=list,
        description=(
            "extra Host names the app answers to, besides the public base URL's host and "
            'loopback (JSON list, e.g. ["lab-pc.local"])'
        ),
    )
    max_body_bytes: int = Field(
        1_000_000, description="largest request body accepted (413 beyond)", gt=0
    )
    trusted_proxies: list[str] = Field(
        default_factory=list,
        description=(
            "addresses of reverse proxies whose X-Forwarded-For names the client (JSON list); "
            "empty: the header is ignored, even from loopback, so the login throttle counts "
            "the address that really connected"
        ),
    )

    @property
    def protocol_path_named(self) -> bool:
        """Whether the environment named the protocol (else ``protocol_path`` is the default)."""
        return "protocol_path" in self.model_fields_set


@lru_cache
def get_settings() -> Settings:
    """The process's settings; tests call ``get_settings.cache_clear()`` after changing the env."""
    return Settings()
