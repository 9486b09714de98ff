"""Checksum manifests of exports and backups: what was written, its SHA-256, under which protocol.

A folder (or zip) of study data carries two files beside the data:

- ``SHA256SUMS``: one ``<hex>  <name>`` line per file, the format ``sha256sum -c`` checks;
- ``manifest.json``: the same checksums, the protocol's SHA-256 the data were collected under,
  the app's version, the time, and what the folder is (``kind``: export or backup).

`verify` recomputes every checksum, checks that ``SHA256SUMS`` says the same as the manifest, and
names the file that differs, is missing, or is new, so a copy that was damaged or edited is
refused before anyone analyses or restores it.

**Signed** manifests (backups): ``signature`` is an HMAC-SHA256 over the manifest's canonical
JSON with a key derived from the study's secret key (``signing_key``). Whoever edits a file and
recomputes its checksums cannot recompute the signature without that key; `verify` with the
key refuses an unsigned manifest or one whose signature does not match.
"""

from __future__ import annotations

import hashlib
import hmac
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
SIGNATURE_FIELD = "signature"
SIGNATURE_ALGORITHM = "HMAC-SHA256"
_SIGNING_CONTEXT = b"study-app manifest signature v1"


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


def signing_key(secret_key: str) -> bytes:
    """The manifest-signing key derived from the study's secret key (not the key itself, so a
    signature tells nothing about the cookies' key)."""
    return hmac.new(secret_key.encode("utf-8"), _SIGNING_CONTEXT, hashlib.sha256).digest()


def _signature(manifest: Mapping[str, Any], key: bytes) -> str:
    unsigned = {k: v for k, v in manifest.items() if k != SIGNATURE_FIELD}
    canonical = json.dumps(unsigned, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hmac.new(key, canonical.encode("utf-8"), hashlib.sha256).hexdigest()


def write(
    folder: Path,
    *,
    kind: str,
    protocol_sha256: str | Iterable[str] | None,
    details: Mapping[str, Any] | None = None,
    key: bytes | None = None,
) -> dict[str, Any]:
    """Checksum every file under ``folder`` and write ``SHA256SUMS`` and ``manifest.json``
    (signed with ``key`` from `signing_key` when one is given)."""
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
    if key is not None:
        manifest[SIGNATURE_FIELD] = {
            "algorithm": SIGNATURE_ALGORITHM,
            "value": _signature(manifest, key),
        }
    (folder / SUMS_NAME).write_text(
        "".join(f"{digest}  {name}\n" for name, digest in files.items()), encoding="utf-8"
    )
    (folder / MANIFEST_NAME).write_text(
        json.dumps(manifest, indent=2, ensure_ascii=False) + "\n", encoding="utf-8"
    )
    return manifest


def _sums_problems(folder: Path, expected: Mapping[str, str]) -> list[str]:
    path = folder / SUMS_NAME
    if not path.is_file():
        return [f"{SUMS_NAME}: missing"]
    listed: dict[str, str] = {}
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        digest, separator, name = line.partition("  ")
        if not separator or len(digest) != 64:
            return [f"{SUMS_NAME}: line {number} is not '<sha256>  <name>'"]
        listed[name] = digest
    if listed != dict(expected):
        return [f"{SUMS_NAME}: does not list the manifest's files and checksums (edited)"]
    return []


def _signature_problems(manifest: Mapping[str, Any], key: bytes) -> list[str]:
    signature = manifest.get(SIGNATURE_FIELD)
    if not isinstance(signature, dict) or signature.get("algorithm") != SIGNATURE_ALGORITHM:
        return [f"{MANIFEST_NAME}: not signed ({SIGNATURE_ALGORITHM} signature missing)"]
    if not hmac.compare_digest(str(signature.get("value", "")), _signature(manifest, key)):
        return [
            f"{MANIFEST_NAME}: the signature does not match: the manifest was edited, or it "
            "was signed with another study's key"
        ]
    return []


def verify(folder: Path, *, key: bytes | None = None) -> dict[str, Any]:
    """The manifest of ``folder`` once every file matches it (and, given ``key``, once its
    signature does); `ManifestError` naming every problem otherwise."""
    folder = Path(folder)
    path = folder / MANIFEST_NAME
    if not path.is_file():
        raise ManifestError(f"{folder} has no {MANIFEST_NAME}: not an export or backup of ours")
    try:
        manifest: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        expected: dict[str, str] = dict(manifest["files"])
    except (ValueError, KeyError, TypeError) as error:
        raise ManifestError(f"{path} is not a readable manifest: {error}") from error
    problems = _signature_problems(manifest, key) if key is not None else []
    problems += _sums_problems(folder, expected)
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
