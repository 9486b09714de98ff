#!/usr/bin/env bash
# Regenerate requirements.lock (every package of `.[dev,ros2,ray]`, pinned, with SHA-256 hashes) from
# pyproject.toml. Versions already in the lock are kept unless pyproject.toml needs others;
# pass --upgrade (or --upgrade-package NAME) to move them. `make` installs from the lock with
# --require-hashes, so commit the new lock with the pyproject.toml change that needs it, then
# run scripts/audit_lock.py.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=${VENV:-.venv}
if [ ! -x "$VENV/bin/uv" ]; then
    echo "lock.sh: installing uv (the resolver) into $VENV" >&2
    "$VENV/bin/python" -m pip install --quiet uv
fi
"$VENV/bin/uv" pip compile pyproject.toml --extra dev --extra ros2 --extra ray --generate-hashes --python-version 3.11 \
    --output-file requirements.lock "$@"
"$VENV/bin/python" scripts/audit_lock.py
