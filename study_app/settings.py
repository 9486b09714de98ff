"""Application settings, read from ``STUDY_APP_*`` environment variables (or a ``.env`` file)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

PACKAGE_DIR = Path(__file__).resolve().parent
PROJECT_DIR = PACKAGE_DIR.parent
DEFAULT_PROTOCOL_PATH = PROJECT_DIR / "protocols" / "senft2020.toml"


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
    secret_key: str = Field(
        "dev-only-change-me",
        description="signs the experimenters' session cookies; set it in production",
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
    host: str = "127.0.0.1"
    port: int = 8000
    public_base_url: str | None = Field(
        None,
        description="base URL participants' tablets reach (for questionnaire links and QR codes)",
    )


@lru_cache
def get_settings() -> Settings:
    """The process's settings; tests call ``get_settings.cache_clear()`` after changing the env."""
    return Settings()
