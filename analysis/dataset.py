"""The tidy tables of one study, as every report and export reads them.

A :class:`StudyDataset` is built once at the edge - from the study database by
``study_app.services.dataset.load_study_dataset`` or from a CSV file by
:meth:`StudyDataset.from_csv` - and trusted afterwards: the CSV loader refuses a missing column,
a non-numeric or out-of-scale score or a duplicated row, naming the line, participant or
column, and keeps a participant without every condition for the ANOVA to leave out (warned;
``strict=True`` refuses).

Tables (all :class:`pandas.DataFrame`, one row per observation)
---------------------------------------------------------------
scores
    ``participant``, one column per within factor (e.g. ``rotation``, ``slide`` with the levels of
    :attr:`StudyDataset.factors`), ``condition`` (a readable label), ``measure``, ``score``: one
    row per participant x condition x measure. ``score`` may be NaN for a missing answer; the
    ANOVA drops such participants listwise and says so.
items
    ``participant``, ``session_position`` (1-based), ``condition``, ``instrument``, ``subscale``,
    ``item_id``, ``value`` (the raw answer, 1..scale_points, before reverse keying),
    ``reverse_keyed`` (bool), ``answered_at``.
crossings
    ``participant``, ``session``, ``condition``, ``task``, ``aisle`` and one column per telemetry
    metric (e.g. ``min_clearance_m``).
notes
    ``participant``, ``session`` (session position, or ``"final"`` for the closing interview),
    ``text``.
excluded
    ``participant``, ``reason``: recruited participants left out of the analysis.
sessions
    ``participant``, ``session_position`` (1-based), ``condition``: when each participant had
    each condition (the counterbalanced order), for the order / period check. Optional: from the
    database, or a CSV's ``session_position`` column; :meth:`StudyDataset.session_order` falls
    back on the items' positions.
item_texts
    ``instrument``, ``subscale``, ``item_id``, ``text``, ``reverse_keyed`` and optionally
    ``low_anchor``, ``high_anchor``: the wording of every item, for the codebook.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.anova import IncompleteDataWarning
from analysis.design_data import refuse_changing_between

SUBJECT_COLUMN = "participant"
CONDITION_COLUMN = "condition"
MEASURE_COLUMN = "measure"
SCORE_COLUMN = "score"

ITEM_COLUMNS = (
    "participant",
    "session_position",
    "condition",
    "instrument",
    "subscale",
    "item_id",
    "value",
    "reverse_keyed",
    "answered_at",
)
CROSSING_KEY_COLUMNS = ("participant", "session", "condition", "task", "aisle")
NOTE_COLUMNS = ("participant", "session", "text")
EXCLUDED_COLUMNS = ("participant", "reason")
ITEM_TEXT_COLUMNS = ("instrument", "subscale", "item_id", "text", "reverse_keyed")
SESSION_COLUMNS = ("participant", "session_position", "condition")
# Optional CSV column: the position of the participant's session in their order (1 = first).
POSITION_COLUMN = "session_position"

# Cells read as a missing score (as R and most statistics packages write them).
MISSING_TOKENS = frozenset({"", "NA", "NaN", "nan", "."})

PAPER_FACTORS: dict[str, tuple[str, ...]] = {"rotation": ("off", "on"), "slide": ("off", "on")}


def _empty(columns: Sequence[str]) -> pd.DataFrame:
    return pd.DataFrame({name: pd.Series(dtype=object) for name in columns})


def empty_items() -> pd.DataFrame:
    """An items table with its columns and no rows."""
    return _empty(ITEM_COLUMNS)


def empty_crossings() -> pd.DataFrame:
    """A crossings table with its key columns and no rows."""
    return _empty(CROSSING_KEY_COLUMNS)


def empty_notes() -> pd.DataFrame:
    """A notes table with its columns and no rows."""
    return _empty(NOTE_COLUMNS)


def empty_excluded() -> pd.DataFrame:
    """An excluded-participants table with its columns and no rows."""
    return _empty(EXCLUDED_COLUMNS)


def empty_sessions() -> pd.DataFrame:
    """A sessions table with its columns and no rows."""
    return _empty(SESSION_COLUMNS)


def empty_item_texts() -> pd.DataFrame:
    """An item-texts table with its columns and no rows."""
    return _empty(ITEM_TEXT_COLUMNS)


def condition_label(levels: Mapping[str, str]) -> str:
    """Readable label of one condition, e.g. ``"rotation on, slide off"``.

    Examples
    --------
    >>> condition_label({"rotation": "on", "slide": "off"})
    'rotation on, slide off'
    """
    return ", ".join(f"{factor} {level}" for factor, level in levels.items())


def condition_grid(factors: Mapping[str, Sequence[str]]) -> list[dict[str, str]]:
    """Every condition of a full factorial design, the first factor varying slowest."""
    names = list(factors)
    return [
        dict(zip(names, combo, strict=True))
        for combo in itertools.product(*(factors[name] for name in names))
    ]


# A decimal comma as European spreadsheets write it: "4,5", "-0,25".
_DECIMAL_COMMA = re.compile(r"[-+]?\d+,\d+")
# Excel's first line naming the separator: sep=, (or sep=; sep=\t), perhaps quoted.
_SEP_LINE = re.compile(rb'^(?:\xef\xbb\xbf)?"?sep=(.)"?[,;\t]*\r?$')


def excel_separator_line(raw: bytes) -> tuple[str | None, int]:
    r"""The separator named by Excel's ``sep=X`` first line and the lines to skip (1), or
    ``(None, 0)`` when the file has no such line.

    Examples
    --------
    >>> excel_separator_line(b"sep=;\nparticipant;rotation\n")
    (';', 1)
    >>> excel_separator_line(b"participant,rotation\n")
    (None, 0)
    """
    match = _SEP_LINE.match(raw.split(b"\n", 1)[0])
    if match is None:
        return None, 0
    return match.group(1).decode("latin-1"), 1


def _read_table(raw: bytes, *, separator: str, skip: int, file_name: str) -> pd.DataFrame:
    """The CSV as a table of stripped strings, its header the column names.

    Read with :mod:`csv` rather than pandas, which would silently shift a row with one field
    too many (it becomes the index) or drop the extra fields: a line with more non-empty fields
    than the header is refused (with the decimal-comma hint where it fits); a shorter line's
    missing fields are empty (missing scores); trailing empty fields are ignored.
    """
    try:
        text = raw.decode("utf-8-sig")  # Excel's "CSV UTF-8" starts with a byte-order mark
    except UnicodeDecodeError as exc:
        raise ValueError(f"{file_name} is not a readable CSV file (not UTF-8): {exc}") from exc
    reader = csv.reader(io.StringIO(text), delimiter=separator, skipinitialspace=True)
    rows: list[list[str]] = []
    lines: list[int] = []
    header: list[str] | None = None
    try:
        for line_number, fields in enumerate(reader, start=1):
            fields = [f.strip() for f in fields]
            if line_number <= skip or not any(fields):
                continue
            if header is None:
                while fields and not fields[-1]:
                    fields.pop()
                header = fields
                continue
            if any(fields[len(header) :]):
                hint = decimal_comma_hint(raw) if separator == "," else ""
                raise ValueError(
                    f"{file_name}: line {line_number} has {len(fields)} fields but the header "
                    f"has {len(header)}{hint}"
                )
            rows.append((fields + [""] * len(header))[: len(header)])
            lines.append(line_number)
    except csv.Error as exc:
        raise ValueError(f"{file_name} is not a readable CSV file: {exc}") from exc
    if header is None:
        raise ValueError(f"{file_name} is not a readable CSV file: it is empty")
    repeated = sorted({name for name in header if header.count(name) > 1})
    if repeated:
        raise ValueError(f"{file_name}: column(s) {', '.join(map(repr, repeated))} appear twice")
    table = pd.DataFrame(rows, columns=header, dtype=str)
    table.attrs["lines"] = lines  # each row's line in the file, for the messages
    return table


def decimal_comma_hint(raw: bytes) -> str:
    """A hint for a comma-separated file whose numbers have decimal commas ("" if none seen)."""
    text = raw.decode("utf-8", errors="replace")
    if re.search(r'"[-+]?\d+,\d+"', text) or re.search(r"(?<![\d.])\d,\d(?![\d.])", text):
        return (
            " (the numbers seem to have decimal commas, which a comma-separated file cannot "
            "hold: save it with semicolons between the columns, or with decimal points)"
        )
    return ""


def csv_separator(raw: bytes) -> str:
    """The separator of a CSV file from its header line: comma, semicolon (European
    spreadsheets) or tab, whichever the header holds most of."""
    header = raw.split(b"\n", 1)[0].decode("utf-8", errors="replace")
    counts = {sep: header.count(sep) for sep in (",", ";", "\t")}
    best = max(counts, key=lambda sep: counts[sep])
    return best if counts[best] > 0 else ","


def _require_columns(table: pd.DataFrame, columns: Sequence[str], *, table_name: str) -> None:
    missing = [name for name in columns if name not in table.columns]
    if missing:
        raise ValueError(f"{table_name} table is missing column(s): {', '.join(missing)}")


@dataclass(frozen=True, eq=False)
class StudyDataset:
    """Everything a report or an export needs from one study, as tidy tables.

    Parameters
    ----------
    scores : pandas.DataFrame
        Long table, one row per participant x condition x measure (see the module docstring).
    factors : mapping of str to sequence of str
        Within factors and their levels in display order, e.g.
        ``{"rotation": ["off", "on"], "slide": ["off", "on"]}``.
    protocol_hash : str
        Hash of the protocol the data were collected under (or of the CSV file it came from).
    protocol_name : str
        Human-readable name of the protocol.
    scale_points : int
        Number of points of the Likert scales (7 in the paper).
    items, crossings, notes, excluded, item_texts : pandas.DataFrame
        Optional tables; empty tables with the right columns by default.
    measure_labels : mapping of str to str
        Display names of the measures (``{"warmth": "Warmth (RoSAS)"}``); the measure code is used
        where none is given.
    source : str
        Where the data came from (a file path, ``"database"``), for the report's provenance line.
    sessions : pandas.DataFrame
        When each participant had each condition (optional; see the module docstring).
    predictions : tuple, optional
        The protocol's predictions (objects or mappings with ``id``, ``dv``, ``effect``,
        ``direction``, ``text``); None when the data did not come with a protocol (the report
        then says that no predictions were registered).
    correction : str
        How the report corrects p across the measures per effect (the protocol's
        ``[analysis] correction``): ``"holm"`` (default), ``"bonferroni"`` or ``"none"``.
    """

    scores: pd.DataFrame
    factors: Mapping[str, Sequence[str]]
    protocol_hash: str
    protocol_name: str = ""
    scale_points: int = 7
    items: pd.DataFrame = field(default_factory=empty_items)
    crossings: pd.DataFrame = field(default_factory=empty_crossings)
    notes: pd.DataFrame = field(default_factory=empty_notes)
    excluded: pd.DataFrame = field(default_factory=empty_excluded)
    item_texts: pd.DataFrame = field(default_factory=empty_item_texts)
    measure_labels: Mapping[str, str] = field(default_factory=dict)
    source: str = ""
    sessions: pd.DataFrame = field(default_factory=empty_sessions)
    # From the study database: everybody enrolled with demographics, consent and status; every
    # flag with its state. Written as participants.csv, flags.csv. From a CSV whose measures are
    # named: its columns with one value per participant (age, gender); else empty.
    roster: pd.DataFrame = field(default_factory=pd.DataFrame)
    flags: pd.DataFrame = field(default_factory=pd.DataFrame)
    predictions: tuple[object, ...] | None = None
    correction: str = "holm"
    # Between-participants factors -> levels (protocol order): a column each in ``scores``,
    # constant within a participant; not part of the conditions.
    between: Mapping[str, Sequence[str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.factors:
            raise ValueError("a study needs at least one within factor")
        normalised = {
            str(name): tuple(str(v) for v in levels) for name, levels in self.factors.items()
        }
        for name, levels in normalised.items():
            if len(levels) < 2 or len(set(levels)) != len(levels):
                raise ValueError(f"factor {name!r} needs two or more distinct levels, got {levels}")
        object.__setattr__(self, "factors", normalised)
        between = {str(n): tuple(str(v) for v in lv) for n, lv in self.between.items()}
        object.__setattr__(self, "between", between)
        if self.scale_points < 2:
            raise ValueError(f"scale_points must be at least 2, got {self.scale_points}")
        _require_columns(
            self.scores,
            [
                SUBJECT_COLUMN,
                *normalised,
                *between,
                CONDITION_COLUMN,
                MEASURE_COLUMN,
                SCORE_COLUMN,
            ],  # fmt: skip
            table_name="scores",
        )
        _require_columns(self.items, ITEM_COLUMNS, table_name="items")
        _require_columns(self.crossings, CROSSING_KEY_COLUMNS, table_name="crossings")
        _require_columns(self.notes, NOTE_COLUMNS, table_name="notes")
        _require_columns(self.excluded, EXCLUDED_COLUMNS, table_name="excluded")
        _require_columns(self.item_texts, ITEM_TEXT_COLUMNS, table_name="item_texts")
        _require_columns(self.sessions, SESSION_COLUMNS, table_name="sessions")

    # ----------------------------------------------------------------- views
    @property
    def factor_names(self) -> list[str]:
        """Names of the within factors, in design order."""
        return list(self.factors)

    @property
    def measures(self) -> list[str]:
        """Measures (dependent variables) in the order they first appear."""
        return list(pd.unique(self.scores[MEASURE_COLUMN]))

    @property
    def participants(self) -> list[str]:
        """Analysed participants in the order they first appear."""
        return list(pd.unique(self.scores[SUBJECT_COLUMN]))

    @property
    def conditions(self) -> list[dict[str, str]]:
        """Every condition as a mapping factor -> level, the first factor varying slowest."""
        return condition_grid(self.factors)

    def session_order(self) -> pd.DataFrame:
        """``participant``, ``session_position``, ``condition``: the sessions table, or the
        positions stored with the item answers; empty when neither is known."""
        if not self.sessions.empty:
            table = self.sessions[list(SESSION_COLUMNS)]
        elif not self.items.empty:
            table = self.items[list(SESSION_COLUMNS)].drop_duplicates()
        else:
            return empty_sessions()
        table = table.dropna().drop_duplicates(subset=["participant", "condition"])
        return (
            table.astype({"participant": str, "condition": str})
            .assign(session_position=lambda t: t["session_position"].astype(int))
            .reset_index(drop=True)
        )

    def measure_label(self, measure: str) -> str:
        """Display name of ``measure`` (its code capitalised when no label was given)."""
        return self.measure_labels.get(measure, measure.replace("_", " ").capitalize())

    def scores_of(self, measure: str) -> pd.DataFrame:
        """The score rows of one measure."""
        if measure not in self.measures:
            raise ValueError(f"unknown measure {measure!r}; the dataset has {self.measures}")
        return self.scores[self.scores[MEASURE_COLUMN] == measure].reset_index(drop=True)

    def wide_by_measure(self) -> pd.DataFrame:
        """One row per participant x condition, one column per measure (the CSV layout)."""
        index = [SUBJECT_COLUMN, *self.factor_names]
        # Not pivot_table: it drops a row whose measures are all missing, and such a row (a
        # participant x condition without any score) must stay, as in the long and wide files.
        keys = self.scores[index].astype(str).drop_duplicates()
        table = keys.reset_index(drop=True)
        for measure in self.measures:
            rows = self.scores[self.scores[MEASURE_COLUMN] == measure]
            values = rows.assign(**{c: rows[c].astype(str) for c in index}).drop_duplicates(
                subset=index
            )
            table = table.merge(
                values[[*index, SCORE_COLUMN]].rename(columns={SCORE_COLUMN: measure}),
                on=index,
                how="left",
            )
        table[self.measures] = table[self.measures].astype(float)
        table.columns.name = None
        return table

    # ----------------------------------------------------------------- loaders
    @classmethod
    def from_csv(
        cls,
        path: str | Path,
        *,
        factors: Mapping[str, Sequence[str]] | None = None,
        measures: Sequence[str] | None = None,
        protocol_name: str | None = None,
        scale_points: int | None = None,
        strict: bool = False,
        between: Mapping[str, Sequence[str]] | None = None,
    ) -> StudyDataset:
        """Read a CSV with one row per participant and condition, one column per measure.

        Parameters
        ----------
        path : str or pathlib.Path
            CSV file with the columns ``participant``, one per factor (``rotation``, ``slide``
            with values ``on``/``off`` by default) and one per dependent variable. An empty cell
            (or ``NA``, ``NaN``, ``.``) is a missing score: the ANOVA drops that participant
            listwise, loudly.
        factors : mapping, optional
            Factor columns and their levels; the paper's rotation x slide (``off``/``on``) by
            default.
        measures : sequence of str, optional
            Dependent-variable columns; every other column by default. Given, the other columns
            that hold one value per participant (age, gender) become the dataset's ``roster``,
            and the exports carry them.
        protocol_name : str, optional
            Name shown in reports; the file name by default.
        scale_points : int, optional
            Points of the answer scale the scores are on: a score outside 1..scale_points is
            refused, naming its line. None (the default): scores that are not answers on a
            known scale (anything finite is kept; the report assumes 7 points for its floor and
            ceiling check).
        strict : bool
            Refuse a participant without a row for every condition. By default such a
            participant is kept in the tables and left out of every measure's ANOVA (listwise,
            as afex does), with an :class:`~analysis.anova.IncompleteDataWarning` naming them and
            the conditions they lack.
        between : mapping, optional
            Between-participants factor columns and their levels: each must hold one level per
            participant (a participant with two is refused, named); the conditions a
            participant needs are those of ``factors`` only.

        The separator is the one Excel's ``sep=,`` first line names, else the header's most
        frequent of comma, semicolon and tab. In a semicolon- or tab-separated file a decimal
        comma (``4,5``) is read as a decimal point, as R's ``read.csv2`` does; in a
        comma-separated file it is refused with a hint.

        Returns
        -------
        StudyDataset
            With ``protocol_hash`` = ``"sha256:<hex>"`` of the file's bytes.

        Raises
        ------
        ValueError
            Missing column, unknown factor level, non-numeric or out-of-scale score, duplicated
            row, or (``strict``) a participant missing a condition; the message names the
            column, line or participant.

        Examples
        --------
        >>> ds = StudyDataset.from_csv("tests/analysis/fixtures/paper_like.csv")  # doctest: +SKIP
        >>> ds.measures  # doctest: +SKIP
        ['warmth', 'likeability']
        """
        path = Path(path)
        raw_bytes = path.read_bytes()
        factor_levels = {k: tuple(v) for k, v in (factors or PAPER_FACTORS).items()}
        between_levels = {k: tuple(v) for k, v in (between or {}).items()}
        separator, skip = excel_separator_line(raw_bytes)
        if separator is None:
            separator = csv_separator(raw_bytes.removeprefix(b"\xef\xbb\xbf"))
        table = _read_table(raw_bytes, separator=separator, skip=skip, file_name=path.name)
        lines = list(table.attrs["lines"])
        table, factor_levels, between_levels = _unreserved_factors(
            table, factor_levels, between_levels, file_name=path.name
        )
        sessions = _csv_sessions(table, factor_levels=factor_levels, file_name=path.name)
        if POSITION_COLUMN in table.columns:
            table = table.drop(columns=POSITION_COLUMN)
        roster = (
            _participant_variables(
                table, skip=[SUBJECT_COLUMN, *factor_levels, *between_levels, *measures]
            )
            if measures is not None
            else pd.DataFrame()
        )
        scores = _validated_long_scores(
            table,
            factor_levels=factor_levels,
            measures=measures,
            file_name=path.name,
            scale_points=scale_points,
            strict=strict,
            lines=lines,
            decimal_comma=separator != ",",
            between_levels=between_levels,
        )
        return cls(
            between=between_levels,
            sessions=sessions,
            scores=scores,
            factors=factor_levels,
            protocol_hash="sha256:" + hashlib.sha256(raw_bytes).hexdigest(),
            protocol_name=protocol_name or f"CSV file {path.name}",
            scale_points=scale_points if scale_points is not None else 7,
            source=str(path),
            roster=roster,
        )


class RenamedFactorWarning(UserWarning):
    """A CSV's factor was read under another name (it had one of the long table's own)."""


def _name_the_measures(column: str) -> str:
    return (
        f"; if {column!r} is not a measure, name the measures "
        "(study-app --measure NAME, repeated; from_csv(measures=...))"
    )


def _participant_variables(table: pd.DataFrame, *, skip: Sequence[str]) -> pd.DataFrame:
    """The CSV's columns besides the design and the named measures that hold one value per
    participant (age, gender, a group code): kept as the dataset's roster, so the exports carry
    them. A column that changes within a participant is no participant variable: left out."""
    others = [c for c in table.columns if c not in set(skip)]
    constant = [
        c for c in others if (table.groupby(SUBJECT_COLUMN, sort=False)[c].nunique() <= 1).all()
    ]
    if not constant:
        return pd.DataFrame()
    people = table[[SUBJECT_COLUMN, *constant]].drop_duplicates(SUBJECT_COLUMN)
    return people.reset_index(drop=True)


# Columns of the tidy long table itself: a factor of the same name would be overwritten by them.
RESERVED_FACTOR_NAMES = (CONDITION_COLUMN, MEASURE_COLUMN, SCORE_COLUMN)


def _unreserved_factors(
    table: pd.DataFrame,
    factor_levels: dict[str, tuple[str, ...]],
    between_levels: dict[str, tuple[str, ...]],
    *,
    file_name: str,
) -> tuple[pd.DataFrame, dict[str, tuple[str, ...]], dict[str, tuple[str, ...]]]:
    """A lab's CSV often calls its one factor ``condition``, a name the long table uses for the
    condition label: such a factor is read as ``Condition`` (``Condition_factor`` if that is
    taken too), with a warning, instead of failing."""
    taken = set(table.columns) | set(factor_levels) | set(between_levels)
    renames: dict[str, str] = {}
    for name in [*factor_levels, *between_levels]:
        if name in RESERVED_FACTOR_NAMES:
            new = name.capitalize()
            if new in taken:
                new = f"{new}_factor"
            renames[name] = new
            taken.add(new)
    if not renames:
        return table, factor_levels, between_levels
    said = ", ".join(f"{old!r} is read as {new!r}" for old, new in renames.items())
    warnings.warn(
        f"{file_name}: factor {said}: the tidy tables use {', '.join(map(repr, renames))} "
        "for a column of their own",
        RenamedFactorWarning,
        stacklevel=3,
    )
    return (
        table.rename(columns=renames),
        {renames.get(k, k): v for k, v in factor_levels.items()},
        {renames.get(k, k): v for k, v in between_levels.items()},
    )


def _csv_sessions(
    table: pd.DataFrame, *, factor_levels: Mapping[str, Sequence[str]], file_name: str
) -> pd.DataFrame:
    """The sessions table from a CSV's optional ``session_position`` column."""
    if POSITION_COLUMN not in table.columns:
        return empty_sessions()
    positions = pd.to_numeric(table[POSITION_COLUMN], errors="coerce")
    bad = positions.isna() | (positions < 1) | (positions % 1 != 0)
    if bad.any():
        first = table.loc[bad].iloc[0]
        raise ValueError(
            f"{file_name}: column {POSITION_COLUMN!r} has {first[POSITION_COLUMN]!r} for "
            f"participant {first[SUBJECT_COLUMN]}; expected a session number 1, 2, ..."
        )
    names = list(factor_levels)
    canonical = {
        f: {str(level).lower(): str(level) for level in levels}
        for f, levels in factor_levels.items()
    }
    return pd.DataFrame(
        {
            "participant": table[SUBJECT_COLUMN].astype(str),
            "session_position": positions.astype(int),
            "condition": [
                condition_label(
                    {
                        f: canonical[f].get(str(v).lower(), str(v))
                        for f, v in zip(names, r, strict=True)
                    }
                )
                for r in table[names].itertuples(index=False)
            ],
        }
    )


def _validated_long_scores(
    table: pd.DataFrame,
    *,
    factor_levels: Mapping[str, Sequence[str]],
    measures: Sequence[str] | None,
    file_name: str,
    scale_points: int | None = None,
    strict: bool = True,
    lines: Sequence[int] | None = None,
    decimal_comma: bool = False,
    between_levels: Mapping[str, Sequence[str]] | None = None,
) -> pd.DataFrame:
    line_of = list(lines) if lines is not None else list(range(2, len(table) + 2))
    factor_names = list(factor_levels)
    between_levels = dict(between_levels or {})
    key = [SUBJECT_COLUMN, *factor_names]
    required = [*key, *between_levels]
    missing = [name for name in required if name not in table.columns]
    if missing:
        raise ValueError(
            f"{file_name}: missing column(s) {', '.join(repr(m) for m in missing)}; the file needs "
            f"{', '.join(required)} and one column per dependent variable"
        )
    # Every other column is taken for a measure unless the caller names them: a refusal of such
    # a column says how to name them (an "age" or "gender" column is no measure).
    guessed = measures is None
    if measures is None:
        measures = [c for c in table.columns if c not in required]
    else:
        absent = [m for m in measures if m not in table.columns]
        if absent:
            raise ValueError(f"{file_name}: missing column(s) {', '.join(repr(m) for m in absent)}")
    if not measures:
        raise ValueError(f"{file_name}: no dependent-variable column besides {', '.join(required)}")
    if table.empty:
        raise ValueError(f"{file_name}: the file has no data rows")

    for row_number, participant in zip(line_of, table[SUBJECT_COLUMN], strict=True):
        if participant == "":
            raise ValueError(f"{file_name}: empty participant in line {row_number}")
    for factor, levels in {**factor_levels, **between_levels}.items():
        canonical = {str(level).lower(): str(level) for level in levels}
        values = table[factor].str.lower().map(canonical)
        bad = values.isna()
        if bad.any():
            first = table.loc[bad].iloc[0]
            raise ValueError(
                f"{file_name}: column {factor!r} has value {first[factor]!r} for participant "
                f"{first[SUBJECT_COLUMN]}; expected one of {', '.join(levels)}"
            )
        table[factor] = values
    for factor in between_levels:
        refuse_changing_between(table, factor=factor, subject=SUBJECT_COLUMN, where=file_name)

    numeric: dict[str, np.ndarray] = {}
    for measure in measures:
        column = np.full(len(table), np.nan)
        for position, text in enumerate(table[measure]):
            if text in MISSING_TOKENS:
                continue
            if decimal_comma and _DECIMAL_COMMA.fullmatch(text):
                text = text.replace(",", ".")
            try:
                value = float(text)
            except ValueError:
                value = np.nan
                ok = False
            else:
                ok = bool(np.isfinite(value))
            if not ok:
                row = table.iloc[position]
                where = condition_label({f: row[f] for f in factor_names})
                hint = (
                    "; it looks like a decimal comma: write decimal points, or save the file "
                    "with semicolons between the columns"
                    if _DECIMAL_COMMA.fullmatch(text)
                    else ""
                )
                raise ValueError(
                    f"{file_name}: non-numeric score {text!r} in column {measure!r} for "
                    f"participant {row[SUBJECT_COLUMN]} ({where}), line {line_of[position]}"
                    f"{hint}{_name_the_measures(measure) if guessed else ''}"
                )
            if scale_points is not None and not 1 <= value <= scale_points:
                row = table.iloc[position]
                where = condition_label({f: row[f] for f in factor_names})
                raise ValueError(
                    f"{file_name}: line {line_of[position]}: score {text} in column "
                    f"{measure!r} for participant {row[SUBJECT_COLUMN]} ({where}) is outside "
                    f"the 1-{scale_points} answer scale"
                    f"{_name_the_measures(measure) if guessed else ''}"
                )
            column[position] = value
        numeric[measure] = column

    duplicated = table.duplicated(subset=key, keep=False)
    if duplicated.any():
        row = table.loc[duplicated].iloc[0]
        where = condition_label({f: row[f] for f in factor_names})
        raise ValueError(
            f"{file_name}: participant {row[SUBJECT_COLUMN]} has more than one row for {where}"
        )
    expected = condition_grid(factor_levels)
    incomplete: dict[str, str] = {}
    for participant, rows in table.groupby(SUBJECT_COLUMN, sort=False):
        present = {tuple(r) for r in rows[factor_names].itertuples(index=False)}
        lacking = [c for c in expected if tuple(c.values()) not in present]
        if lacking:
            labels = "; ".join(condition_label(c) for c in lacking)
            if strict:
                raise ValueError(
                    f"{file_name}: participant {participant!s} is missing condition(s): {labels}"
                )
            incomplete[str(participant)] = labels
    if incomplete:
        detail = "; ".join(f"{p} ({labels})" for p, labels in incomplete.items())
        warnings.warn(
            f"{file_name}: {len(incomplete)} participant(s) without a row for every condition, "
            f"left out of every measure's ANOVA: {detail}",
            IncompleteDataWarning,
            stacklevel=3,
        )

    base = table[required].copy()
    base[CONDITION_COLUMN] = [
        condition_label(dict(zip(factor_names, r, strict=True)))
        for r in base[factor_names].itertuples(index=False)
    ]
    frames = []
    for measure in measures:
        part = base.copy()
        part[MEASURE_COLUMN] = measure
        part[SCORE_COLUMN] = numeric[measure]
        frames.append(part)
    long = pd.concat(frames, ignore_index=True)
    order = {tuple(c.values()): i for i, c in enumerate(expected)}
    long["_condition_order"] = [order[tuple(r)] for r in long[factor_names].itertuples(index=False)]
    participant_order = {p: i for i, p in enumerate(pd.unique(table[SUBJECT_COLUMN]))}
    long["_participant_order"] = long[SUBJECT_COLUMN].map(participant_order)
    measure_order = {m: i for i, m in enumerate(measures)}
    long["_measure_order"] = long[MEASURE_COLUMN].map(measure_order)
    long = long.sort_values(["_measure_order", "_participant_order", "_condition_order"])
    long = long.drop(columns=["_condition_order", "_participant_order", "_measure_order"])
    return long.reset_index(drop=True)
