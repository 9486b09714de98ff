"""The lockfile and its audit: the lock covers pyproject.toml, a vulnerable pin fails the audit."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
AUDIT = [sys.executable, str(ROOT / "scripts" / "audit_lock.py")]


def _name(requirement: str) -> str:
    match = re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", requirement)
    assert match, requirement
    return re.sub(r"[-_.]+", "-", match.group(0)).lower()


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*AUDIT, *args], capture_output=True, text=True, check=False)


def test_the_lock_pins_every_requirement_with_hashes() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    wanted = {_name(r) for r in project["dependencies"] + extras["dev"] + extras["ros2"]}
    text = (ROOT / "requirements.lock").read_text()
    pinned = {
        re.sub(r"[-_.]+", "-", m.group(1)).lower()
        for m in re.finditer(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==", text, re.M)
    }
    assert wanted - pinned == set(), "run scripts/lock.sh: the lock misses these"
    blocks = re.split(r"\n(?=[A-Za-z0-9])", text.split("\n", 2)[2])
    unhashed = [b.split("==")[0] for b in blocks if "==" in b and "--hash=sha256:" not in b]
    assert unhashed == []


def test_a_vulnerable_pin_fails_the_audit_and_is_named(tmp_path: Path) -> None:
    lock = tmp_path / "requirements.lock"
    lock.write_text("jinja2==2.10 \\\n    --hash=sha256:00\nidna==3.10 \\\n    --hash=sha256:00\n")
    result = _run("--lock", str(lock), "--accepted", str(tmp_path / "none.txt"))
    assert result.returncode == 1, result.stdout + result.stderr
    assert "VULNERABLE jinja2==2.10: PYSEC-2019-217" in result.stdout
    assert "idna" not in result.stdout.split("\n", 1)[1]  # a safe pin is not reported
    assert "days old" in result.stdout  # the age of the advisory copy is always said


def test_an_accepted_advisory_is_listed_not_failed(tmp_path: Path) -> None:
    lock = tmp_path / "requirements.lock"
    lock.write_text("jinja2==2.10.1\n")
    accepted = tmp_path / "accepted.txt"
    accepted.write_text("# why\nPYSEC-2021-66  sandboxed templates are not used\nPYSEC-0000-1 x\n")
    result = _run("--lock", str(lock), "--accepted", str(accepted))
    assert result.returncode == 0, result.stdout
    assert "accepted   jinja2==2.10.1: PYSEC-2021-66: sandboxed templates" in result.stdout
    assert "PYSEC-0000-1 matches no pinned version" in result.stdout


def test_a_lock_without_pins_is_an_error_not_a_pass(tmp_path: Path) -> None:
    lock = tmp_path / "requirements.lock"
    lock.write_text("# nothing here\n")
    result = _run("--lock", str(lock))
    assert result.returncode == 2 and "pins no package" in result.stderr
