"""Fixtures of the fault tests: a throwaway PostgreSQL cluster that a test may crash."""

from __future__ import annotations

import contextlib
import os
import pwd
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text

from study_app.migrate import upgrade
from tests.faults._harness import free_port


def _postgres_bin() -> Path | None:
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"))
    return found[-1].parent if found else None


@dataclass
class Cluster:
    """A PostgreSQL cluster of its own (data directory, port): stop, start, crash at will."""

    bin_dir: Path
    data_dir: Path
    port: int
    log_file: Path
    as_user: str | None

    @property
    def url(self) -> str:
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/faults"

    def _run(self, *args: str, timeout_s: float = 60) -> None:
        command = [str(self.bin_dir / args[0]), *args[1:]]
        if self.as_user:  # PostgreSQL refuses to run as root
            command = ["runuser", "-u", self.as_user, "--", *command]
        subprocess.run(command, check=True, timeout=timeout_s, capture_output=True)

    def start(self) -> None:
        options = (
            f"-p {self.port} -c listen_addresses=127.0.0.1 -k {self.data_dir} "
            "-c fsync=off -c max_connections=60"
        )
        self._run(
            "pg_ctl",
            "-D",
            str(self.data_dir),
            "-l",
            str(self.log_file),
            "-o",
            options,
            "-w",
            "start",
        )

    def crash(self) -> None:
        """Stop like a power cut: no checkpoint, every connection cut."""
        self._run("pg_ctl", "-D", str(self.data_dir), "-m", "immediate", "-w", "stop")

    def log(self) -> str:
        return self.log_file.read_text(errors="replace") if self.log_file.exists() else ""


@pytest.fixture
def throwaway_postgres() -> Iterator[Cluster]:
    """A fresh cluster on a free port with a migrated database ``faults`` (trust auth)."""
    bin_dir = _postgres_bin()
    if bin_dir is None:
        if os.environ.get("CI"):
            pytest.fail("PostgreSQL's initdb is not installed; .ci/run must install it")
        pytest.skip("PostgreSQL server binaries not installed")
    as_user = "postgres" if os.geteuid() == 0 else None
    root = Path(tempfile.mkdtemp(prefix="pg-faults-"))
    if as_user:
        account = pwd.getpwnam(as_user)
        os.chown(root, account.pw_uid, account.pw_gid)
    cluster = Cluster(bin_dir, root / "data", free_port(), root / "postgres.log", as_user)
    try:
        cluster._run(
            "initdb",
            "-D",
            str(cluster.data_dir),
            "-A",
            "trust",
            "-U",
            "postgres",
            "-E",
            "UTF8",
            "--no-sync",
        )
        cluster.start()
        admin = create_engine(
            cluster.url.replace("/faults", "/postgres"), isolation_level="AUTOCOMMIT"
        )
        with admin.connect() as connection:
            connection.execute(text("CREATE DATABASE faults"))
        admin.dispose()
        upgrade(cluster.url)
        yield cluster
    finally:
        with contextlib.suppress(Exception):
            cluster.crash()
        time.sleep(0.2)
        shutil.rmtree(root, ignore_errors=True)
