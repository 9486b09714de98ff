"""The wheel works outside the source tree: built, installed in a fresh virtualenv, then
``db init``, ``simulate`` and ``serve`` run from an empty folder - the migrations, protocols,
maps, questionnaire data, templates and static files all come from inside the package.

The fresh venv gets the wheel with ``--no-deps``; the dependencies come from the project's venv
through a ``.pth`` line (its site-packages as a plain path: its own ``.pth`` files, among them
the editable install of this checkout, are not run), so nothing is downloaded but the build
backend the wheel's own build asks for.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import sysconfig
import time
import urllib.request
from pathlib import Path

import pytest

from study_app.resources import SOURCE_DIR

pytestmark = pytest.mark.slow


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _run(args: list[str], *, cwd: Path, env: dict[str, str], timeout_s: float = 300) -> str:
    done = subprocess.run(
        args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout_s, check=False
    )
    assert done.returncode == 0, f"{args}: {done.returncode}\n{done.stdout}\n{done.stderr}"
    return done.stdout + done.stderr


def test_the_installed_wheel_runs_from_an_empty_folder(tmp_path: Path) -> None:
    # Neither this checkout on the path nor its settings: the installed copy alone.
    env = {k: v for k, v in os.environ.items() if not k.startswith(("STUDY_APP_", "PYTHON"))}
    # Build from a copy, so the build leaves nothing (build/, *.egg-info) in the checkout.
    source = tmp_path / "source"
    shutil.copytree(
        SOURCE_DIR,
        source,
        ignore=shutil.ignore_patterns(
            ".git",
            ".venv",
            "build",
            "dist",
            "*.egg-info",
            "__pycache__",
            "artifacts",
            "*.db*",
            ".mypy_cache",
            ".ruff_cache",
            ".pytest_cache",
            "node_modules",
        ),
    )
    dist = tmp_path / "dist"
    built = _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", str(dist), str(source)],
        cwd=tmp_path,
        env=env,
        timeout_s=600,
    )
    # Every data folder is a listed package: no warning per folder on each install.
    assert "Package would be ignored" not in built and "is absent from the" not in built, built
    [wheel] = list(dist.glob("study_app-*.whl"))

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], cwd=tmp_path, env=env)
    python = venv / "bin" / "python"
    _run(
        [str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        cwd=tmp_path,
        env=env,
    )
    site = Path(
        _run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            cwd=tmp_path,
            env=env,
        ).strip()
    )
    (site / "project_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")

    empty = tmp_path / "lab"
    empty.mkdir()
    env["STUDY_APP_DATABASE_URL"] = f"sqlite:///{empty / 'study.db'}"
    where = _run(
        [str(python), "-c", "import study_app, sys; print(study_app.__file__)"], cwd=empty, env=env
    )
    assert str(site) in where and str(SOURCE_DIR) not in where, where

    study_app = str(venv / "bin" / "study-app")
    assert "study-app" in _run([study_app, "--version"], cwd=empty, env=env)
    _run([study_app, "db", "init"], cwd=empty, env=env)
    assert (empty / "study.db").exists()
    simulated = _run(
        [study_app, "simulate", "--rotation", "on", "--slide", "on", "--json"], cwd=empty, env=env
    )
    assert "min_clearance_m" in simulated

    port = _free_port()
    server = subprocess.Popen(
        [study_app, "serve", "--port", str(port)],
        cwd=empty,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=2) as r:
                    assert r.status == 200
                    break
            except OSError:
                assert server.poll() is None, server.stdout.read() if server.stdout else ""
                assert time.monotonic() < deadline, "serve did not answer within 60 s"
                time.sleep(0.3)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/login", timeout=5) as page:
            assert "<form" in page.read().decode()
        with urllib.request.urlopen(
            f"http://127.0.0.1:{port}/static/dashboard/dashboard.css", timeout=5
        ) as css:
            assert css.status == 200
    finally:
        server.send_signal(signal.SIGTERM)
        output, _ = server.communicate(timeout=20)
    assert "accounts   none yet" in output, output
    assert "senft2020" in output
    assert sorted(p.name for p in empty.iterdir() if not p.name.startswith("study.db")) in (
        [],
        ["study.db.secret_key"],
    ), list(empty.iterdir())
