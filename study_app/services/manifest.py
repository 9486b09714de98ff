"""Checksum manifests of exports and backups: what was written, its SHA-256, under which protocol.

A folder (or zip) of study data carries two files beside the data:

- ``SHA256SUMS``: one ``<hex>  <name>`` line per file, the format ``sha256sum -c`` checks;
- ``manifest.json``: the same checksums, the protocol's SHA-256 the data were collected under,
  the app's version, the time, and what the folder is (``kind``: export or backup).

`verify` recomputes every checksum and names the file that differs, is missing, or is new, so
a copy that was damaged or edited is refused before anyone analyses or restores it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from study_app import __version__

SUMS_NAME = "SHA256SUMS"
MANIFEST_NAME = "manifest.json"
_OWN_FILES = frozenset({SUMS_NAME, MANIFEST_NAME})
_CHUNK = 1 << 20


class ManifestError(ValueError):
    """A folder whose files do not match its manifest (the message names each problem)."""


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        while chunk := handle.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _data_files(folder: Path) -> list[Path]:
    return sorted(
        p
        for p in folder.rglob("*")
        if p.is_file() and p.relative_to(folder).as_posix() not in _OWN_FILES
    )


def write(
    folder: Path,
    *,
    kind: str,
    protocol_sha256: str | Iterable[str] | None,
    details: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Checksum every file under ``folder`` and write ``SHA256SUMS`` and ``manifest.json``."""
    folder = Path(folder)
    files = {p.relative_to(folder).as_posix(): sha256_of(p) for p in _data_files(folder)}
    hashes = [protocol_sha256] if isinstance(protocol_sha256, str) else list(protocol_sha256 or [])
    manifest = {
        "kind": kind,
        "created_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "study_app_version": __version__,
        "protocol_sha256": hashes[0] if len(hashes) == 1 else hashes,
        "files": files,
        **dict(details or {}),
    }
    (folder / SUMS_NAME).write_text(
        "".join(f"{digest}  {name}\n" for name, digest in files.items()), encoding="utf-8"
    )
    (folder / MANIFEST_NAME).write_text(
        json.dumps(manifest, indent=2, ensure_ascii=False) + "\n", encoding="utf-8"
    )
    return manifest


def verify(folder: Path) -> dict[str, Any]:
    """The manifest of ``folder`` once every file matches it; `ManifestError` otherwise."""
    folder = Path(folder)
    path = folder / MANIFEST_NAME
    if not path.is_file():
        raise ManifestError(f"{folder} has no {MANIFEST_NAME}: not an export or backup of ours")
    try:
        manifest: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        expected: dict[str, str] = dict(manifest["files"])
    except (ValueError, KeyError, TypeError) as error:
        raise ManifestError(f"{path} is not a readable manifest: {error}") from error
    problems = []
    present = {p.relative_to(folder).as_posix(): p for p in _data_files(folder)}
    for name, digest in sorted(expected.items()):
        if name not in present:
            problems.append(f"{name}: missing")
        elif sha256_of(present[name]) != digest:
            problems.append(f"{name}: SHA-256 differs from the manifest (damaged or changed)")
    problems += [f"{name}: not in the manifest" for name in sorted(set(present) - set(expected))]
    if problems:
        raise ManifestError(f"{folder} does not match its manifest:\n  " + "\n  ".join(problems))
    return manifest
