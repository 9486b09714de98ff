"""Where a factor's robot overrides stand in the protocol text, for error messages.

``tomllib`` keeps no positions, so the text is scanned for the table headers: the n-th
``[[factors]]``, its ``[factors.robot]`` table (or an inline ``robot = {...}``), the level's line
and the line that names the key. Good enough for the files people write by hand; when the
layout is unusual the nearest enclosing line is given.
"""

from __future__ import annotations

import re

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(?:#.*)?$")


def _table_name(raw: str) -> str:
    return raw.replace('"', "").replace("'", "").replace(" ", "")


def factor_line(
    text: str, factor_index: int, level: str | None = None, key: str = ""
) -> int | None:
    """The 1-based line of factor ``factor_index``'s ``level`` and ``key`` (None: not found)."""
    count = -1
    inside = False  # in a table of the factor asked for
    best: int | None = None
    level_found = False
    level_pattern = None
    if level is not None:
        level_pattern = re.compile(rf"""^\s*(["']?){re.escape(level)}\1\s*=""")
    leaf = key.rsplit(".", 1)[-1]
    for number, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header:
            name = _table_name(header.group(2))
            if header.group(1) == "[[" and name == "factors":
                count += 1
                if count == factor_index:
                    best = number
                elif count > factor_index:
                    break
                inside = count == factor_index
            else:
                inside = count == factor_index and name.startswith("factors.")
                if inside and name == "factors.robot" and level is None:
                    return number
            continue
        if not inside:
            continue
        if level_pattern is not None and level_pattern.match(line):
            best, level_found = number, True
        elif level_pattern is not None and not level_found and re.match(r"^\s*robot\s*=", line):
            best = number  # an inline robot table: its level is somewhere on or after it
        if key and (level_found or level is None) and (key in line or leaf in line):
            return number
    return best
