"""Participant codes: one normal form, no invisible characters, no look-alikes of a used code.

A code is what the experimenter types and reads back on the dashboard, the exports and the
paper's tables, so two codes that *look* the same must not name two people. ``normalise_code``
applies NFKC (full-width ``Ｐ０１`` is ``P01``) and strips the ends, then refuses control,
format (zero-width, bidi overrides such as U+202E), private-use, unassigned and line/paragraph
separator characters, and spaces other than a single U+0020. ``lookalike_of`` compares a code's
*skeleton* (case folded, Cyrillic and Greek letters that look Latin mapped to Latin, ``0/O``,
``1/l/I``, ``5/S`` folded) with the codes in use, so ``P0l`` or a Cyrillic ``Р01`` is refused
beside ``P01``. Codes mixing Latin with Cyrillic or Greek letters are refused outright.
"""

from __future__ import annotations

import unicodedata
from collections.abc import Iterable

MAX_CODE_CHARS = 40
_REFUSED_CATEGORIES = {
    "Cc": "a control character",
    "Cf": "an invisible formatting character (zero-width or text direction)",
    "Co": "a private-use character",
    "Cn": "an unassigned character",
    "Cs": "a lone surrogate",
    "Zl": "a line separator",
    "Zp": "a paragraph separator",
}
# Letters that render like Latin ones in common fonts (a small, deliberate subset of Unicode's
# confusables.txt: the scripts a lab's keyboard is likely to produce by accident).
# fmt: off
_CONFUSABLE = str.maketrans(
    {
        # Cyrillic
        "а": "a", "в": "b", "с": "c", "е": "e", "һ": "h", "і": "i", "ј": "j", "к": "k",
        "м": "m", "н": "h", "о": "o", "р": "p", "ԛ": "q", "ѕ": "s", "т": "t", "у": "y",
        "х": "x", "ԝ": "w", "ӏ": "l",
        # Greek
        "α": "a", "β": "b", "ε": "e", "η": "n", "ι": "i", "κ": "k", "μ": "u", "ν": "v",
        "ο": "o", "ρ": "p", "τ": "t", "υ": "u", "χ": "x", "ω": "w", "ς": "s",
        # digits and Latin letters that read alike
        "0": "o", "1": "l", "i": "l", "5": "s", "2": "z", "8": "b",
        "_": "-", ".": "-",
    }
)
# fmt: on


class CodeError(ValueError):
    """A participant code that cannot be used; the message says which character and why."""


def _script(char: str) -> str | None:
    """The script of a letter as far as mixing matters here (Latin, Cyrillic, Greek), else None."""
    if not char.isalpha():
        return None
    name = unicodedata.name(char, "")
    for script in ("LATIN", "CYRILLIC", "GREEK"):
        if name.startswith(script):
            return script
    return None


def normalise_code(raw: str) -> str:
    """The code as stored: NFKC, ends stripped; ``CodeError`` for what no code may contain."""
    code = unicodedata.normalize("NFKC", raw).strip()
    if not code:
        raise CodeError("a participant needs a code")
    if len(code) > MAX_CODE_CHARS:
        raise CodeError(f"a participant code may have at most {MAX_CODE_CHARS} characters")
    for position, char in enumerate(code, start=1):
        category = unicodedata.category(char)
        problem = _REFUSED_CATEGORIES.get(category)
        if problem is None and category == "Zs" and char != " ":
            problem = "a space other than the ordinary one"
        if problem is not None:
            raise CodeError(
                f"the participant code contains {problem} (U+{ord(char):04X}) at position "
                f"{position}; type the code again without it"
            )
    if "  " in code:
        raise CodeError("the participant code contains two spaces in a row")
    scripts = {s for s in map(_script, code) if s is not None}
    if len(scripts) > 1:
        raise CodeError(
            "the participant code mixes letters of "
            + " and ".join(sorted(s.title() for s in scripts))
            + " scripts, which look alike; use one alphabet"
        )
    return code


def skeleton(code: str) -> str:
    """What ``code`` looks like: two codes with one skeleton are too easily confused."""
    folded = unicodedata.normalize("NFKD", code.casefold())
    without_marks = "".join(c for c in folded if not unicodedata.combining(c))
    return without_marks.translate(_CONFUSABLE).replace(" ", "")


def lookalike_of(code: str, existing: Iterable[str]) -> str | None:
    """The code in ``existing`` that ``code`` equals or looks like, else None."""
    target = skeleton(code)
    for other in existing:
        if other == code or skeleton(other) == target:
            return other
    return None
