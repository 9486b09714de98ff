"""Exports of a study for other tools: CSV (long, wide), SPSS .sav with labels, codebook.

Files written by :func:`export_dataset` (all UTF-8; CSV with a header row, ``.`` decimal point):

``scores_long.csv``
    One row per participant x condition x measure (the tidy table).
``scores_wide.csv`` / ``scores_wide.sav``
    One row per participant: order group, condition order and demographics (from the study's
    roster) and each condition's session position where known, then one column per measure x
    condition (``warmth_rotation_on_slide_off``): what SPSS, JASP and jamovi expect for a
    repeated-measures ANOVA, with order as a between factor if wanted. The ``.sav`` carries
    variable labels and measurement levels.
``scores_by_condition.csv`` / ``scores_by_condition.sav``
    One row per participant x condition, one column per measure, factors as numeric codes
    1..k with value labels in the ``.sav`` (``1 = on``, ``2 = off`` for a switch, from any source).
``items.csv`` (and ``items_wide.sav`` with the answer-scale anchors as value labels),
``crossings.csv``, ``notes.csv``, ``excluded.csv``
    The other tables of the :class:`~analysis.dataset.StudyDataset`, as they are.
``codebook.json`` / ``codebook.md``
    Every variable of every file, item texts, scale points, condition labels, the protocol hash.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from analysis.dataset import StudyDataset, condition_label
from analysis.spreadsheet_safe import safe_table

SPSS_NAME_MAX_BYTES = 64


def spss_name(name: str) -> str:
    """A valid SPSS variable name: letters, digits and ``_``, starting with a letter, <= 64 bytes.

    Examples
    --------
    >>> spss_name("warmth rotation-on")
    'warmth_rotation_on'
    >>> spss_name("1st item")
    'v_1st_item'
    """
    cleaned = re.sub(r"[^A-Za-z0-9_]", "_", name.strip())
    cleaned = re.sub(r"_+", "_", cleaned).strip("_") or "v"
    if not cleaned[0].isalpha():
        cleaned = "v_" + cleaned
    return cleaned[:SPSS_NAME_MAX_BYTES]


# SPSS's reserved words cannot name a variable.
SPSS_RESERVED = frozenset(
    {"ALL", "AND", "BY", "EQ", "GE", "GT", "LE", "LT", "NE", "NOT", "OR", "TO", "WITH"}
)


def unique_spss_names(names: Sequence[str]) -> dict[str, str]:
    """Valid, distinct SPSS names for ``names`` (the .sav keeps each original as its label).

    A name without ASCII letters or digits (Japanese, say) becomes ``v_`` plus a short hash of
    it, so two such names stay apart; names equal after cleaning, or equal ignoring case (SPSS
    does), get ``_2``, ``_3``; a reserved word gets a trailing ``_``.

    Examples
    --------
    >>> names = unique_spss_names(["warmth", "Warmth", "温かさ", "好感度", "by"])
    >>> list(names.values())
    ['warmth', 'Warmth_2', 'v_d18bdf', 'v_10ab1c', 'by_']
    """
    result: dict[str, str] = {}
    taken: set[str] = set()
    for name in names:
        base = spss_name(name)
        if not re.search(r"[A-Za-z0-9]", re.sub(r"^v_?", "", base)) or (
            base != name and not name.isascii()
        ):
            digest = hashlib.sha256(name.encode()).hexdigest()[:6]
            base = spss_name(f"{base}_{digest}" if base != "v" else f"v_{digest}")
        if base.upper() in SPSS_RESERVED:
            base += "_"
        candidate, number = base, 2
        while candidate.lower() in taken:
            suffix = f"_{number}"
            candidate = base[: SPSS_NAME_MAX_BYTES - len(suffix)] + suffix
            number += 1
        taken.add(candidate.lower())
        result[name] = candidate
    return result


def column_name(text: str) -> str:
    """A table column from free text: runs of anything but letters (of any script), digits and
    ``_`` become one ``_``, so names in Japanese stay apart (the .sav maps them to SPSS names).

    Examples
    --------
    >>> column_name("likeability (Godspeed)"), column_name("温かさ 1")
    ('likeability_Godspeed', '温かさ_1')
    """
    cleaned = re.sub(r"[^\w]+", "_", text.strip())
    return re.sub(r"_+", "_", cleaned).strip("_") or "v"


def wide_column(measure: str, levels: Mapping[str, str]) -> str:
    """Column of one measure x condition in the wide table: ``warmth_rotation_on_slide_off``."""
    parts = [measure] + [f"{factor}_{level}" for factor, level in levels.items()]
    return column_name("_".join(parts))


# The roster's participant-level variables in the wide file (an order or group factor and the
# covariates a between-participants analysis needs), with their labels; absent ones are skipped.
PARTICIPANT_VARIABLES = {
    "order": ("order", "Order group (number of the counterbalancing sequence)"),
    "conditions": ("condition_order", "Condition order (first > ... > last)"),
    "group": ("group", "Between-participants group"),
    "age": ("age", "Age (years)"),
    "gender": ("gender", "Gender"),
}
# The study database's roster columns about the enrolment itself, not the participant: not in
# the wide file. Any other roster column (a CSV's own age, handedness, ...) is.
ENROLMENT_COLUMNS = (
    "participant", "status", "enrolled_at", "consent_version", "consented_at", "completed_at",
    "excluded_at", "exclusion_reason", "withdrawn_at", "withdrawal_data",
)  # fmt: skip
# Their SPSS measurement level (the scores are "scale", session positions "ordinal").
NOMINAL_WIDE = ("order", "condition_order", "group", "gender")


def _participant_columns(
    dataset: StudyDataset, index: pd.Index
) -> tuple[dict[str, pd.Series], dict[str, str], dict[str, str]]:
    """The between-participants factors, order, group and demographics (from the study's
    roster), then each condition's session
    position (1 = first; from the sessions or the item answers) for ``index``'s participants:
    what an order or carry-over check in SPSS or jamovi needs next to the scores. Also each
    one's SPSS measurement level."""
    columns: dict[str, pd.Series] = {}
    labels: dict[str, str] = {}
    levels_of: dict[str, str] = {}
    if dataset.between:
        groups = _between_levels(dataset)
        for name, group_levels in dataset.between.items():
            columns[name] = groups[name].reindex(index)
            labels[name] = f"Between-participants factor {name} ({', '.join(group_levels)})"
            levels_of[name] = "nominal"
    roster = dataset.roster
    if not roster.empty and "participant" in roster.columns:
        people = roster.assign(participant=roster["participant"].astype(str))
        people = people.drop_duplicates("participant").set_index("participant")
        for source, (name, label) in PARTICIPANT_VARIABLES.items():
            if source in people.columns:
                columns[name] = _numeric_or_text(people[source].reindex(index))
                labels[name] = label
                levels_of[name] = "nominal" if name in NOMINAL_WIDE else "scale"
        for source in people.columns:
            if source in PARTICIPANT_VARIABLES or source in ENROLMENT_COLUMNS:
                continue
            name = column_name(str(source))
            if name in columns:
                continue
            columns[name] = _numeric_or_text(people[source].reindex(index))
            labels[name] = str(source)
            numeric = pd.api.types.is_numeric_dtype(columns[name])
            levels_of[name] = "scale" if numeric else "nominal"
    order = dataset.session_order()
    if not order.empty:
        position = order.pivot(index="participant", columns="condition", values="session_position")
        for levels in dataset.conditions:
            condition = condition_label(levels)
            name = column_name("session_" + "_".join(f"{f}_{v}" for f, v in levels.items()))
            cell = position[condition] if condition in position.columns else pd.Series()
            columns[name] = cell.reindex(index).astype(float)
            labels[name] = f"Session position of {condition} (1 = first)"
            levels_of[name] = "ordinal"
    return columns, labels, levels_of


def _numeric_or_text(values: pd.Series) -> pd.Series:
    """Numbers where every given value is one (an age, an order number; "" = not given, a
    missing value), else text."""
    given = values.where(values.astype(str).str.strip() != "")
    numbers = pd.to_numeric(given, errors="coerce")
    if numbers.notna().sum() == given.notna().sum():
        return numbers.astype(float)
    return given.fillna("").astype(str)


def wide_scores(dataset: StudyDataset) -> tuple[pd.DataFrame, dict[str, str]]:
    """One row per participant: the order, group and demographic variables there are, each
    condition's session position, then one column per measure x condition; and the labels."""
    factor_names = dataset.factor_names
    index = pd.Index(dataset.participants, name="participant")
    columns, people_labels, spss_levels = _participant_columns(dataset, index)
    labels = {"participant": "Participant code", **people_labels}
    for measure in dataset.measures:
        rows = dataset.scores_of(measure)
        for levels in dataset.conditions:
            mask = pd.Series(True, index=rows.index)
            for factor in factor_names:
                mask &= rows[factor].astype(str) == levels[factor]
            cell = rows.loc[mask].set_index("participant")["score"]
            name = wide_column(measure, levels)
            base, number = name, 2
            while name in columns:  # "my score (1-7)" and "my score [1-7]" clean alike
                name, number = f"{base}_{number}", number + 1
            columns[name] = cell.reindex(index).astype(float)
            labels[name] = f"{_measure_label(dataset, measure)}: {condition_label(levels)}"
    table = pd.DataFrame(columns, index=index).reset_index()
    table["participant"] = table["participant"].astype(str)
    table.attrs["spss_levels"] = spss_levels  # the rest (the scores) are "scale"
    return table, labels


def _measure_label(dataset: StudyDataset, measure: str) -> str:
    """A measure's variable label: the label the study gave it, else its name as written (not
    the report's capitalised form, which would make "wärme" and "Wärme" one label)."""
    return dataset.measure_labels.get(measure, measure)


def _between_levels(dataset: StudyDataset) -> pd.DataFrame:
    """Each participant's level of every between-participants factor (index: participant)."""
    names = list(dataset.between)
    table = dataset.scores[["participant", *names]].drop_duplicates("participant")
    return table.astype(str).set_index("participant")


def scores_by_condition(dataset: StudyDataset) -> pd.DataFrame:
    """One row per participant x condition, one column per measure (the CSV input layout),
    with the between-participants factors after the within ones."""
    table = dataset.wide_by_measure()
    table["participant"] = table["participant"].astype(str)
    if dataset.between:
        groups = _between_levels(dataset)
        position = 1 + len(dataset.factor_names)
        for offset, name in enumerate(dataset.between):
            table.insert(position + offset, name, table["participant"].map(groups[name]))
    return table


def _write_sav(
    table: pd.DataFrame,
    path: Path,
    *,
    labels: Mapping[str, str],
    value_labels: Mapping[str, Mapping[int, str]] | None = None,
    measure_levels: Mapping[str, str] | None = None,
) -> None:
    import pyreadstat

    renamed = unique_spss_names([str(c) for c in table.columns])
    data = table.rename(columns=renamed)
    pyreadstat.write_sav(
        data,
        str(path),
        column_labels={renamed[c]: str(labels.get(c, c)) for c in table.columns},
        variable_value_labels={
            renamed[c]: {code: text for code, text in v.items()}
            for c, v in (value_labels or {}).items()
            if c in renamed
        },
        variable_measure={renamed[c]: m for c, m in (measure_levels or {}).items() if c in renamed},
    )


def _factor_codes(dataset: StudyDataset) -> dict[str, dict[str, int]]:
    """Numeric codes of the within and the between factors' levels."""
    factors = {**dataset.factors, **dataset.between}
    return {factor: factor_level_codes(levels) for factor, levels in factors.items()}


def factor_level_codes(levels: Sequence[str]) -> dict[str, int]:
    """Numeric codes of a factor's levels in the .sav: ``on`` = 1, ``off`` = 2 for a switch,
    whatever order the source lists them in (the protocol says on, off; a CSV off, on);
    other factors 1..k in their listed order.

    Examples
    --------
    >>> factor_level_codes(["off", "on"])
    {'on': 1, 'off': 2}
    """
    ordered = ["on", "off"] if set(levels) == {"on", "off"} else list(levels)
    return {level: code for code, level in enumerate(ordered, start=1)}


def _items_wide(dataset: StudyDataset) -> tuple[pd.DataFrame, dict[str, str]]:
    items = dataset.items
    keys = ["participant", "session_position", "condition"]
    item_key = items["instrument"].astype(str) + "_" + items["item_id"].astype(str)
    table = items.assign(item_key=item_key.map(column_name)).pivot_table(
        index=keys, columns="item_key", values="value", aggfunc="first"
    )
    table.columns.name = None
    table = table.reset_index()
    table["participant"] = table["participant"].astype(str)
    labels = {
        "participant": "Participant code",
        "session_position": "Session (1 = first)",
        "condition": "Condition",
    }
    texts = dataset.item_texts
    for row in items.drop_duplicates(["instrument", "item_id"]).itertuples():
        key = column_name(f"{row.instrument}_{row.item_id}")
        match = texts[
            (texts["instrument"].astype(str) == str(row.instrument))
            & (texts["item_id"].astype(str) == str(row.item_id))
        ]
        text = str(match["text"].iloc[0]) if not match.empty else str(row.item_id)
        labels[key] = f"{row.instrument} {row.subscale}: {text}"
    return table, labels


def _answer_value_labels(dataset: StudyDataset, column: str) -> dict[int, str]:
    """Endpoint labels of an item's answer scale (anchors if known, else the numbers)."""
    labels: dict[int, str] = {
        1: "1 (lowest)",
        dataset.scale_points: f"{dataset.scale_points} (highest)",
    }
    texts = dataset.item_texts
    if {"low_anchor", "high_anchor"} <= set(texts.columns):
        for row in texts.itertuples():
            if column_name(f"{row.instrument}_{row.item_id}") == column:
                if isinstance(row.low_anchor, str) and row.low_anchor:
                    labels[1] = row.low_anchor
                if isinstance(row.high_anchor, str) and row.high_anchor:
                    labels[dataset.scale_points] = row.high_anchor
    return labels


def export_dataset(dataset: StudyDataset, out_dir: str | Path) -> dict[str, Path]:
    """Write every export of ``dataset`` into ``out_dir`` (created if needed).

    Returns
    -------
    dict
        File name -> path of every file written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}

    def csv(name: str, table: pd.DataFrame) -> None:
        path = out / name
        safe_table(table).to_csv(path, index=False)  # no cell a spreadsheet runs as formula
        written[name] = path

    csv("scores_long.csv", dataset.scores)
    wide, wide_labels = wide_scores(dataset)
    csv("scores_wide.csv", wide)
    _write_sav(
        wide,
        out / "scores_wide.sav",
        labels=wide_labels,
        measure_levels={
            c: wide.attrs["spss_levels"].get(c, "scale") for c in wide.columns if c != "participant"
        },
    )
    written["scores_wide.sav"] = out / "scores_wide.sav"

    by_condition = scores_by_condition(dataset)
    csv("scores_by_condition.csv", by_condition)
    codes = _factor_codes(dataset)
    coded = by_condition.copy()
    for factor, mapping in codes.items():
        coded[factor] = coded[factor].astype(str).map(mapping).astype(int)
    condition_labels = {
        "participant": "Participant code",
        **{f: f"Factor {f}" for f in dataset.factor_names},
        **{f: f"Between-participants factor {f}" for f in dataset.between},
        **{m: _measure_label(dataset, m) for m in dataset.measures},
    }
    _write_sav(
        coded,
        out / "scores_by_condition.sav",
        labels=condition_labels,
        value_labels={f: {code: level for level, code in m.items()} for f, m in codes.items()},
        measure_levels={
            **{f: "nominal" for f in [*dataset.factor_names, *dataset.between]},
            **{m: "scale" for m in dataset.measures},
        },
    )
    written["scores_by_condition.sav"] = out / "scores_by_condition.sav"

    csv("items.csv", dataset.items)
    if not dataset.items.empty:
        items_wide, item_labels = _items_wide(dataset)
        value_labels = {
            c: _answer_value_labels(dataset, c)
            for c in items_wide.columns
            if c not in ("participant", "session_position", "condition")
        }
        _write_sav(
            items_wide,
            out / "items_wide.sav",
            labels=item_labels,
            value_labels=value_labels,
            measure_levels={c: "ordinal" for c in value_labels},
        )
        written["items_wide.sav"] = out / "items_wide.sav"
    csv("crossings.csv", dataset.crossings)
    csv("notes.csv", dataset.notes)
    csv("excluded.csv", dataset.excluded)
    # The study database's session times, who ran them, the questionnaire language; everybody
    # enrolled with demographics and consent; every flag with its state.
    for name, table in (
        ("sessions.csv", dataset.sessions),
        ("participants.csv", dataset.roster),
        ("flags.csv", dataset.flags),
    ):
        if not table.empty:
            csv(name, table)

    codebook = build_codebook(dataset, wide=wide, wide_labels=wide_labels)
    (out / "codebook.json").write_text(json.dumps(codebook, indent=2, ensure_ascii=False) + "\n")
    written["codebook.json"] = out / "codebook.json"
    (out / "codebook.md").write_text(render_codebook_markdown(codebook))
    written["codebook.md"] = out / "codebook.md"
    return written


def _variables(table: pd.DataFrame, described: Mapping[str, str]) -> list[dict[str, Any]]:
    variables = []
    for column in table.columns:
        kind = "number" if pd.api.types.is_numeric_dtype(table[column]) else "text"
        if pd.api.types.is_bool_dtype(table[column]):
            kind = "boolean"
        variables.append({"name": str(column), "type": kind, "label": described.get(column, "")})
    return variables


def build_codebook(
    dataset: StudyDataset,
    *,
    wide: pd.DataFrame | None = None,
    wide_labels: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """The codebook of ``dataset``'s exports as a JSON-serialisable dict."""
    if wide is None or wide_labels is None:
        wide, wide_labels = wide_scores(dataset)
    factor_labels = {
        **{f: f"within factor, levels {', '.join(ls)}" for f, ls in dataset.factors.items()},
        **{
            f: f"between-participants factor, levels {', '.join(ls)}"
            for f, ls in dataset.between.items()
        },
    }
    common = {
        "participant": "Participant code",
        "condition": "Condition label",
        "measure": "Measure (dependent variable) code",
        "score": f"Score: mean of the measure's items, 1..{dataset.scale_points}",
        "session_position": "Position of the session in the participant's order (1 = first)",
        "session": "Session position, or 'final' for the closing interview",
        "instrument": "Questionnaire instrument",
        "subscale": "Subscale of the instrument",
        "item_id": "Item identifier",
        "value": f"Raw answer 1..{dataset.scale_points}, before reverse keying",
        "reverse_keyed": "True if the item is reverse keyed (score = scale_points + 1 - value)",
        "answered_at": "Time the answer was saved (ISO 8601, UTC)",
        "task": "Shopping task within the session (1..3)",
        "aisle": "Aisle of the crossing (left or right)",
        "text": "Interview note",
        "reason": "Why the participant was excluded",
        **factor_labels,
    }
    by_condition = scores_by_condition(dataset)
    codes = _factor_codes(dataset)
    files: dict[str, Any] = {
        "scores_long.csv": {
            "description": "one row per participant x condition x measure",
            "variables": _variables(dataset.scores, common),
        },
        "scores_wide.csv": {
            "description": "one row per participant: order, demographics and session "
            "positions where known, then one column per measure x condition (also "
            "scores_wide.sav)",
            "variables": [
                {
                    "name": name,
                    "type": "number" if pd.api.types.is_numeric_dtype(wide[name]) else "text",
                    "label": lab,
                }
                for name, lab in wide_labels.items()
            ],
        },
        "scores_by_condition.csv": {
            "description": "one row per participant x condition, one column per measure; in "
            "scores_by_condition.sav the factors are numeric codes with value labels",
            "variables": _variables(
                by_condition,
                {**common, **{m: dataset.measure_label(m) for m in dataset.measures}},
            ),
            "value_codes_in_sav": {
                f: {str(c): lv for lv, c in m.items()} for f, m in codes.items()
            },
        },
        "items.csv": {
            "description": "item-level answers (items_wide.sav: one row per participant x "
            "session, one column per item)",
            "variables": _variables(dataset.items, common),
        },
        "crossings.csv": {
            "description": "telemetry metrics per crossing (units in the column names)",
            "variables": _variables(dataset.crossings, common),
        },
        "notes.csv": {
            "description": "interview notes",
            "variables": _variables(dataset.notes, common),
        },
        "excluded.csv": {
            "description": "recruited participants left out of the analysis",
            "variables": _variables(dataset.excluded, common),
        },
    }
    items = [
        {key: (bool(value) if key == "reverse_keyed" else value) for key, value in row.items()}
        for row in dataset.item_texts.astype(object)
        .where(dataset.item_texts.notna(), None)
        .to_dict("records")
    ]
    return {
        "protocol_name": dataset.protocol_name,
        "protocol_hash": dataset.protocol_hash,
        "source": dataset.source,
        "scale_points": dataset.scale_points,
        "factors": {f: list(levels) for f, levels in dataset.factors.items()},
        "conditions": [{"label": condition_label(c), **c} for c in dataset.conditions],
        "measures": [{"name": m, "label": dataset.measure_label(m)} for m in dataset.measures],
        "participants": {
            "analysed": len(dataset.participants),
            "excluded": dataset.excluded.astype(object).to_dict("records"),
        },
        "files": files,
        "items": items,
    }


def _md_escape(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render_codebook_markdown(codebook: Mapping[str, Any]) -> str:
    """The codebook as a Markdown document."""
    lines = [
        f"# Codebook: {codebook['protocol_name']}",
        "",
        f"- Protocol hash: `{codebook['protocol_hash']}`",
        f"- Source: {codebook['source'] or 'n/a'}",
        f"- Answer scale: 1 to {codebook['scale_points']}",
        f"- Participants analysed: {codebook['participants']['analysed']}; excluded: "
        f"{len(codebook['participants']['excluded'])}",
        "",
        "## Factors and conditions",
        "",
    ]
    for factor, levels in codebook["factors"].items():
        lines.append(f"- **{factor}**: {', '.join(levels)}")
    lines += ["", "| condition | " + " | ".join(codebook["factors"]) + " |"]
    lines.append("|---" * (len(codebook["factors"]) + 1) + "|")
    for condition in codebook["conditions"]:
        cells = [condition[f] for f in codebook["factors"]]
        lines.append(f"| {condition['label']} | " + " | ".join(cells) + " |")
    lines += ["", "## Measures", ""]
    for measure in codebook["measures"]:
        lines.append(f"- `{measure['name']}`: {measure['label']}")
    if codebook["participants"]["excluded"]:
        lines += ["", "## Excluded participants", "", "| participant | reason |", "|---|---|"]
        for row in codebook["participants"]["excluded"]:
            lines.append(f"| {_md_escape(row['participant'])} | {_md_escape(row['reason'])} |")
    lines += ["", "## Files", ""]
    for name, spec in codebook["files"].items():
        lines += [f"### {name}", "", spec["description"], ""]
        if spec["variables"]:
            lines += ["| variable | type | label |", "|---|---|---|"]
            for variable in spec["variables"]:
                label = _md_escape(variable["label"])
                lines.append(f"| `{variable['name']}` | {variable['type']} | {label} |")
        else:
            lines.append("(no columns)")
        if "value_codes_in_sav" in spec:
            lines.append("")
            for factor, codes in spec["value_codes_in_sav"].items():
                coded = ", ".join(f"{code} = {level}" for code, level in codes.items())
                lines.append(f"- `{factor}` in the .sav: {coded}")
        lines.append("")
    lines += ["## Items", ""]
    if codebook["items"]:
        lines += [
            "| instrument | subscale | item | text | reverse keyed |",
            "|---|---|---|---|---|",
        ]
        for item in codebook["items"]:
            lines.append(
                f"| {_md_escape(item['instrument'])} | {_md_escape(item['subscale'])} | "
                f"`{_md_escape(item['item_id'])}` | {_md_escape(item['text'])} | "
                f"{'yes' if item.get('reverse_keyed') else 'no'} |"
            )
    else:
        lines.append("No item texts in this dataset (scores only).")
    return "\n".join(lines) + "\n"
