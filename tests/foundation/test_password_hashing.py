"""The production password hashes: argon2id at RFC 9106's parameters, and accounts hashed with
other parameters re-hashed at them on their next login.

The rest of the suite hashes at argon2's cheapest parameters (``tests/conftest.py``,
``_cheap_password_hashes``); these tests are where the production parameters are checked.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from argon2 import PasswordHasher, extract_parameters, profiles
from sqlmodel import Session

from study_app.services import accounts

PASSWORD = "correct horse battery"


def test_the_app_hashes_at_rfc_9106_parameters_outside_the_tests() -> None:
    # A fresh interpreter: the module's own hasher, not the one the test process swapped in.
    printed = subprocess.run(
        [
            sys.executable,
            "-c",
            f"from study_app.services import accounts; print(accounts.hash_password({PASSWORD!r}))",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout.strip()
    parameters = extract_parameters(printed)
    # RFC 9106's second recommended option (64 MiB, 3 passes, 4 lanes): argon2-cffi's default
    assert parameters == profiles.RFC_9106_LOW_MEMORY, parameters
    assert PasswordHasher().verify(printed, PASSWORD)


def test_a_login_rehashes_a_cheap_hash_at_the_production_parameters(
    sqlite_db: Session, monkeypatch: pytest.MonkeyPatch
) -> None:
    user = accounts.create_user(
        db=sqlite_db, username="carol", password=PASSWORD, role="experimenter"
    )
    cheap = user.password_hash
    assert extract_parameters(cheap) == profiles.CHEAPEST  # what the test process hashes with
    monkeypatch.setattr(
        accounts, "_hasher", PasswordHasher.from_parameters(profiles.RFC_9106_LOW_MEMORY)
    )
    assert accounts.authenticate(db=sqlite_db, username="carol", password="wrong-password") is None
    assert user.password_hash == cheap  # a wrong password changes nothing
    assert accounts.authenticate(db=sqlite_db, username="carol", password=PASSWORD) is user
    assert extract_parameters(user.password_hash) == profiles.RFC_9106_LOW_MEMORY
    # and the new hash is the same password's
    assert accounts.authenticate(db=sqlite_db, username="carol", password=PASSWORD) is user
