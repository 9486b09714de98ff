"""The key that signs the dashboard's cookies: given, or generated once and kept in a file.

``STUDY_APP_SECRET_KEY`` set: it must not be a published default or a short word (the app
refuses to start: a cookie signed with a guessable key would log anybody in). Unset: a random
key is generated on the first start and written with mode 0600 to ``STUDY_APP_SECRET_KEY_FILE``,
by default beside a SQLite database (``study.db`` -> ``study.db.secret_key``) or, for
PostgreSQL, in ``$XDG_STATE_HOME/study-app/`` (``~/.local/state/study-app/``). Later starts,
and the other workers of the same server, read the same file. A key file that other users may
read is refused, as ssh refuses a readable private key.
"""

from __future__ import annotations

import hashlib
import math
import os
import secrets
import stat
from collections import Counter
from pathlib import Path

from sqlalchemy.engine import make_url

MIN_SECRET_KEY_CHARS = 16
# A long key can still be guessable ("aaaaaaaaaaaaaaaa", "abababab..."): its characters'
# empirical entropy (Shannon, bits per character x length) must reach this, and it must use
# this many different characters. 16 random URL-safe characters carry 60 bits here (the
# lowest of 100000 draws: 44).
MIN_SECRET_KEY_BITS = 40.0
MIN_DISTINCT_CHARS = 8
# Values that were shipped as defaults or appear in examples: signing with them is no secret.
KNOWN_WEAK_KEYS = frozenset(
    {
        "dev-only-change-me",
        "change-me",
        "changeme",
        "secret",
        "secret-key",
        "your-secret-key",
        "please-change-me",
        "test",
        "password",
    }
)
GENERATED_KEY_BYTES = 48


class SecretKeyError(RuntimeError):
    """The configured secret key (or its file) cannot be used; the message says what to do."""


def check_secret_key(key: str) -> str:
    """``key`` if it may sign cookies, else ``SecretKeyError`` naming the problem."""
    if key.strip().lower() in KNOWN_WEAK_KEYS:
        raise SecretKeyError(
            f"STUDY_APP_SECRET_KEY is the published value {key!r}: anyone could sign a login "
            "cookie with it. Unset it (a key is then generated and stored) or set a random one, "
            "e.g. python -c 'import secrets; print(secrets.token_urlsafe(48))'"
        )
    if len(key) < MIN_SECRET_KEY_CHARS:
        raise SecretKeyError(
            f"STUDY_APP_SECRET_KEY has {len(key)} characters; use at least "
            f"{MIN_SECRET_KEY_CHARS} random ones (or unset it to have one generated)"
        )
    distinct, bits = len(set(key)), estimated_bits(key)
    if distinct < MIN_DISTINCT_CHARS or bits < MIN_SECRET_KEY_BITS:
        raise SecretKeyError(
            f"STUDY_APP_SECRET_KEY is too regular to be secret: {distinct} different "
            f"characters, about {abs(bits):.0f} bits (at least {MIN_DISTINCT_CHARS} and "
            f"{MIN_SECRET_KEY_BITS:.0f} needed). Use a random one, e.g. "
            "python -c 'import secrets; print(secrets.token_urlsafe(48))'"
        )
    return key


def estimated_bits(key: str) -> float:
    """The key's empirical entropy: length x Shannon entropy of its character frequencies."""
    counts = Counter(key)
    n = len(key)
    return -n * sum(c / n * math.log2(c / n) for c in counts.values()) if n else 0.0


def default_key_file(database_url: str) -> Path:
    """Where a generated key lives when no file is configured (see the module docstring)."""
    url = make_url(database_url)
    if url.get_backend_name() == "sqlite" and url.database not in (None, "", ":memory:"):
        return (
            Path(str(url.database))
            .resolve()
            .with_name(Path(str(url.database)).name + ".secret_key")
        )
    state = Path(os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state")
    # One file per database, so two studies on one machine do not share their cookies' key.
    digest = hashlib.sha256(url.render_as_string(hide_password=True).encode()).hexdigest()[:12]
    return state / "study-app" / f"secret_key-{digest}"


def _read_key_file(path: Path) -> str:
    mode = path.stat().st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SecretKeyError(
            f"{path} may be read by other users (mode {stat.filemode(mode)}); run: chmod 600 {path}"
        )
    key = path.read_text(encoding="utf-8").strip()
    return check_secret_key(key)


def load_or_create_key_file(path: Path) -> str:
    """The key stored in ``path``, created (mode 0600, atomically) if there is none yet."""
    if path.exists():
        return _read_key_file(path)
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    key = secrets.token_urlsafe(GENERATED_KEY_BYTES)
    try:
        # O_EXCL: when two workers start at once one writes, the other reads what it wrote.
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        return _read_key_file(path)
    with os.fdopen(fd, "w", encoding="utf-8") as handle:
        handle.write(key + "\n")
    return key


def resolve_secret_key(
    *, secret_key: str | None, secret_key_file: Path | None, database_url: str
) -> str:
    """The key the app signs with: the configured one (checked) or the stored, generated one."""
    if secret_key is not None and secret_key != "":
        return check_secret_key(secret_key)
    return load_or_create_key_file(secret_key_file or default_key_file(database_url))
