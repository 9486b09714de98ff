"""Cells that a spreadsheet would run as a formula, written as text instead (CSV injection).

Excel, LibreOffice and Google Sheets treat a cell starting with ``=``, ``+``, ``-``, ``@``, a tab
or a carriage return as a formula: an interview note ``=HYPERLINK("http://...")`` in
``notes.csv`` would become a live link (or worse, a DDE call) on the analyst's machine. Such a
text cell gets a leading apostrophe, which spreadsheets show as nothing and treat as "this is
text" (OWASP's recommendation). Numbers are left alone: ``-0.5`` stays a number.

Every CSV writer of the project passes its cells through ``safe_cell`` or its tables through
``safe_table``.
"""

from __future__ import annotations

from typing import Any

import pandas as pd

FORMULA_PREFIXES = ("=", "+", "-", "@", "\t", "\r")


def safe_cell(value: Any) -> Any:
    """``value``, with an apostrophe in front if it is text a spreadsheet would evaluate."""
    if isinstance(value, str) and value.startswith(FORMULA_PREFIXES):
        return "'" + value
    return value


def safe_table(table: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``table`` whose text cells (and column names) are ``safe_cell``-ed."""
    out = table.copy()
    for column in out.columns:
        if out[column].dtype == object or pd.api.types.is_string_dtype(out[column]):
            out[column] = out[column].map(safe_cell)
    out.columns = [safe_cell(c) for c in out.columns]
    return out
