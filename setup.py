"""Packaging beyond what pyproject.toml can say: the repository's top-level ``migrations/`` and
``protocols/`` folders go into the wheel as ``study_app._migrations`` and ``study_app._protocols``
(one copy each; ``study_app.resources`` finds them installed or in a checkout)."""

from setuptools import find_packages, setup

SHIPPED_FOLDERS = {
    "study_app._migrations": "migrations",
    "study_app._migrations.versions": "migrations/versions",
    "study_app._protocols": "protocols",
}

setup(
    packages=find_packages(include=["study_app*", "analysis*"]) + list(SHIPPED_FOLDERS),
    package_dir=SHIPPED_FOLDERS,
)
