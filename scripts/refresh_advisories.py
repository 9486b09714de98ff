"""Rebuild scripts/advisories/pypi.json from a checkout of PyPA's advisory database.

The dependency audit (scripts/audit_lock.py) must work where no vulnerability service answers:
this machine reaches PyPI's package index but neither its per-release JSON API (which carries
the advisories) nor OSV. So the advisories of PyPA's database (github.com/pypa/advisory-database,
OSV format, one YAML file per advisory) are kept here, condensed: per package, each advisory's
id, aliases, a one-line summary and its affected version ranges.

Usage: python scripts/refresh_advisories.py PATH/TO/advisory-database [--commit SHA --date ISO]
(needs PyYAML). Commit the new file with the database's commit and date in the message.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

OUT = Path(__file__).resolve().parent / "advisories" / "pypi.json"


def normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def condense(record: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    if record.get("withdrawn"):
        return []
    out = []
    for affected in record.get("affected") or []:
        package = affected.get("package") or {}
        if package.get("ecosystem") != "PyPI" or not package.get("name"):
            continue
        ranges = []
        for block in affected.get("ranges") or []:
            if block.get("type") != "ECOSYSTEM":
                continue
            current: dict[str, str] = {}
            for event in block.get("events") or []:
                current.update({k: str(v) for k, v in event.items()})
                if "fixed" in current or "last_affected" in current:
                    ranges.append(current)
                    current = {}
            if current:
                ranges.append(current)
        entry: dict[str, Any] = {
            "id": record["id"],
            "aliases": sorted(record.get("aliases") or []),
            "summary": (record.get("summary") or record.get("details") or "")
            .strip()
            .split("\n")[0][:160],
            "ranges": ranges,
        }
        if not ranges:  # only explicit versions are known
            entry["versions"] = [str(v) for v in affected.get("versions") or []]
        out.append((normalise(package["name"]), entry))
    return out


def main() -> int:
    import yaml

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("database", type=Path, help="checkout of pypa/advisory-database")
    parser.add_argument("--commit", help="its commit (default: git rev-parse HEAD there)")
    parser.add_argument("--date", help="its commit date (default: from git)")
    args = parser.parse_args()
    commit, date = args.commit, args.date
    if commit is None or date is None:
        line = subprocess.run(
            ["git", "-C", str(args.database), "log", "-1", "--format=%H %cI"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
        commit, date = commit or line[0], date or line[1]
    packages: dict[str, list[dict[str, Any]]] = {}
    for path in sorted((args.database / "vulns").rglob("*.yaml")):
        for name, entry in condense(yaml.safe_load(path.read_text(encoding="utf-8"))):
            packages.setdefault(name, []).append(entry)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    with OUT.open("w", encoding="utf-8") as handle:
        header = {
            "source": "pypa/advisory-database",
            "commit": commit,
            "date": date,
            "packages": len(packages),
        }
        handle.write('{"meta": ' + json.dumps(header) + ',\n"advisories": {\n')
        names = sorted(packages)
        for k, name in enumerate(names):  # one line per package: reviewable diffs
            tail = ",\n" if k < len(names) - 1 else "\n"
            handle.write(f"{json.dumps(name)}: {json.dumps(packages[name])}{tail}")
        handle.write("}}\n")
    print(f"{OUT}: {sum(map(len, packages.values()))} advisories of {len(packages)} packages")
    return 0


if __name__ == "__main__":
    sys.exit(main())
