"""Files the app ships: the migrations and the protocols, found where they are.

The repository keeps ``migrations/`` and ``protocols/`` at its top level (the project's layout);
the wheel carries them inside the package as ``study_app._migrations`` and
``study_app._protocols`` (``setup.py`` maps the folders, one copy of each). Installed, they are
read through `importlib.resources`; from a source checkout, from the repository.
"""

from __future__ import annotations

import importlib.util
from importlib import resources
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
SOURCE_DIR = PACKAGE_DIR.parent


def _shipped(package: str, folder: str) -> Path:
    try:
        root = resources.files(package)
    except ModuleNotFoundError:
        return SOURCE_DIR / folder
    # An installed wheel is unpacked on disk, so its files have paths (Alembic needs one).
    if isinstance(root, Path):
        return root
    # The shipped folders have no __init__.py (they are the repository's folders as they are):
    # a namespace package, whose one location is the folder.
    spec = importlib.util.find_spec(package)
    locations = list(spec.submodule_search_locations or []) if spec else []
    if not locations:
        return SOURCE_DIR / folder
    return Path(locations[0])


def migrations_dir() -> Path:
    """The Alembic scripts (``env.py``, ``versions/``)."""
    return _shipped("study_app._migrations", "migrations")


def protocols_dir() -> Path:
    """The study protocols shipped with the app (``senft2020.toml``: the paper's study)."""
    return _shipped("study_app._protocols", "protocols")


def protocol_file(name: str) -> Path:
    return protocols_dir() / name
