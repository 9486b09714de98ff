"""Check every version pinned in requirements.lock against known vulnerabilities; exit 1 if any.

The advisories are PyPA's advisory database kept in scripts/advisories/pypi.json (see
scripts/refresh_advisories.py for why a copy, and how to refresh it). Every run says how old
that copy is: an advisory published after it is not seen, so refresh it before a study starts.
An advisory that does not apply to us can be accepted in scripts/advisories/accepted.txt, one
``ID  reason`` per line; an accepted ID that no longer matches anything is reported too.

Usage: python scripts/audit_lock.py [--lock requirements.lock] [--advisories FILE] [--json]
Exit codes: 0 no known vulnerability, 1 vulnerable pins, 2 the lock or advisories unreadable.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from packaging.version import InvalidVersion, Version

HERE = Path(__file__).resolve().parent
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)(?:\[[^\]]*\])?==([^\s;\\]+)")


def normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def read_lock(path: Path) -> dict[str, str]:
    pins = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        match = PIN.match(line)
        if match:
            pins[normalise(match.group(1))] = match.group(2)
    return pins


def _v(text: str) -> Version | None:
    try:
        return Version(text)
    except InvalidVersion:
        return None


def affects(advisory: dict[str, Any], version: str) -> bool:
    """Whether ``version`` lies in one of the advisory's affected ranges (OSV semantics)."""
    pinned = _v(version)
    if pinned is None:
        return False
    if version in advisory.get("versions", []):
        return True
    for block in advisory.get("ranges", []):
        introduced = _v(block.get("introduced", "0")) or Version("0")
        if pinned < introduced:
            continue
        if "fixed" in block:
            fixed = _v(block["fixed"])
            if fixed is not None and pinned < fixed:
                return True
        elif "last_affected" in block:
            last = _v(block["last_affected"])
            if last is not None and pinned <= last:
                return True
        else:  # introduced and never fixed
            return True
    return False


def read_accepted(path: Path) -> dict[str, str]:
    accepted = {}
    if path.is_file():
        for line in path.read_text(encoding="utf-8").splitlines():
            line = line.split("#", 1)[0].strip()
            if line:
                ident, _, reason = line.partition(" ")
                accepted[ident] = reason.strip()
    return accepted


def audit(lock: Path, advisories_path: Path, accepted_path: Path) -> dict[str, Any]:
    pins = read_lock(lock)
    if not pins:
        raise ValueError(f"{lock} pins no package (name==version lines): nothing would be checked")
    data = json.loads(advisories_path.read_text(encoding="utf-8"))
    meta, advisories = data["meta"], data["advisories"]
    accepted = read_accepted(accepted_path)
    found, ignored, used = [], [], set()
    for name, version in sorted(pins.items()):
        for advisory in advisories.get(name, []):
            if not affects(advisory, version):
                continue
            ids = {advisory["id"], *advisory.get("aliases", [])}
            hit = {
                "package": name,
                "version": version,
                "id": advisory["id"],
                "aliases": advisory.get("aliases", []),
                "summary": advisory.get("summary", ""),
                "fixed": [b["fixed"] for b in advisory.get("ranges", []) if "fixed" in b],
            }
            match = ids & set(accepted)
            if match:
                used |= match
                ignored.append({**hit, "reason": accepted[sorted(match)[0]]})
            else:
                found.append(hit)
    snapshot = datetime.fromisoformat(meta["date"])
    age_days = (datetime.now(UTC) - snapshot).days
    return {
        "lock": str(lock),
        "packages_checked": len(pins),
        "advisory_source": meta["source"],
        "advisory_commit": meta["commit"],
        "advisory_date": meta["date"],
        "advisory_age_days": age_days,
        "vulnerable": found,
        "accepted": ignored,
        "accepted_unused": sorted(set(accepted) - used),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--lock", type=Path, default=HERE.parent / "requirements.lock")
    parser.add_argument("--advisories", type=Path, default=HERE / "advisories" / "pypi.json")
    parser.add_argument("--accepted", type=Path, default=HERE / "advisories" / "accepted.txt")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args(argv)
    try:
        report = audit(args.lock, args.advisories, args.accepted)
    except (OSError, ValueError, KeyError) as error:
        print(f"audit_lock: error: {error}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(
            f"audit_lock: {report['packages_checked']} pinned packages of {report['lock']} against "
            f"{report['advisory_source']} as of {report['advisory_date'][:10]} "
            f"({report['advisory_age_days']} days old: later advisories are not seen)"
        )
        for hit in report["vulnerable"]:
            fixed = ", ".join(hit["fixed"]) or "no fixed release"
            print(
                f"  VULNERABLE {hit['package']}=={hit['version']}: {hit['id']} "
                f"({', '.join(hit['aliases'])}) fixed in {fixed}: {hit['summary']}"
            )
        for hit in report["accepted"]:
            print(f"  accepted   {hit['package']}=={hit['version']}: {hit['id']}: {hit['reason']}")
        for ident in report["accepted_unused"]:
            print(f"  note: accepted advisory {ident} matches no pinned version any more")
        if not report["vulnerable"]:
            print("audit_lock: no known vulnerability in the locked versions")
    return 1 if report["vulnerable"] else 0


if __name__ == "__main__":
    sys.exit(main())
