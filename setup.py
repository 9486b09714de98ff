"""Packaging beyond what pyproject.toml can say: the repository's top-level ``migrations/`` and
``protocols/`` folders go into the wheel as ``study_app._migrations`` and ``study_app._protocols``
(one copy each; ``study_app.resources`` finds them installed or in a checkout)."""

from setuptools import find_namespace_packages, setup

SHIPPED_FOLDERS = {
    "study_app._migrations": "migrations",
    "study_app._migrations.versions": "migrations/versions",
    "study_app._protocols": "protocols",
    "study_app._protocols.examples": "protocols/examples",
}

# Namespace packages too: the data folders (templates, static files, maps, questionnaire data)
# have no __init__.py; listed, setuptools ships them without a warning per folder (~360 lines
# on every `make serve` when they were left to its guess).
PACKAGES = find_namespace_packages(
    include=["study_app*", "analysis*"], exclude=["*.__pycache__", "study_app._*"]
)

setup(
    packages=PACKAGES + list(SHIPPED_FOLDERS),
    package_dir=SHIPPED_FOLDERS,
)
