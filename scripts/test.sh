#!/usr/bin/env bash
# The whole test suite, as CI runs it: system packages, PostgreSQL, then pytest (SQLite and
# PostgreSQL, real browser, real robot-controller process). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/install-system-deps.sh
eval "$(scripts/start-postgres.sh)"
export STUDY_APP_TEST_POSTGRES_URL

# The ROS 2 tests (tests/ros2, marker ros2) need the [ros2] extra (ROS 2 wheels; docs/ros2.md):
# requirements.lock pins it with the rest, so a venv made by `make` has it. Say so if not.
.venv/bin/python -c "import rclpy" || {
    echo "test.sh: rclpy missing: the venv was not made from requirements.lock (make clean-venv)" >&2
    exit 1
}

# The Ray executor's test (tests/sweep) needs the [ray] extra, pinned in the lock as well.
.venv/bin/python -c "import ray" || {
    echo "test.sh: ray missing: the venv was not made from requirements.lock (make clean-venv)" >&2
    exit 1
}

.venv/bin/ruff check .
# Known vulnerabilities in the locked versions fail the run (scripts/audit_lock.py says which
# advisory snapshot it used and how old it is).
.venv/bin/python scripts/audit_lock.py
# pytest's own exit code is kept: 5 (nothing collected) fails the run like any failure.
# The 25 slowest tests are listed at the end: the suite has a ~30-minute budget on 2 cores.
.venv/bin/python -m pytest --durations=25 "$@"
