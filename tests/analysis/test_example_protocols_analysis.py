"""The example protocols analysed end to end: ``analyze --protocol`` and ``power --protocol`` on
protocols/examples/*.toml, with lab-style CSVs made from the afex reference sets (so the numbers
are checked against R, not only produced)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from study_app.cli.main import app

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "protocols" / "examples"
FIXTURES = Path(__file__).parent / "fixtures"
REFERENCES = json.loads((FIXTURES / "design_references.json").read_text())


def _run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, list(args))
    return result.exit_code, result.stdout, result.stderr


def _lab_csv(tmp_path: Path, name: str, renames: dict[str, str], levels: dict) -> Path:
    """A reference set as a lab's export: its factors renamed to the protocol's ids and levels,
    the score as a ``warmth`` column."""
    sets = pd.read_csv(FIXTURES / "design_reference_sets.csv", dtype=str, keep_default_na=False)
    data = sets[sets["set"] == name]
    table = pd.DataFrame({"participant": data["participant"]})
    for old, new in renames.items():
        mapping = levels.get(old, {})
        table[new] = [mapping.get(v, v) for v in data[old]]
    table["warmth"] = data["score"]
    path = tmp_path / f"{name}.csv"
    table.to_csv(path, index=False)
    return path


def _effect(name: str, factors: set[str]) -> dict:
    return next(
        e
        for e in REFERENCES[name]["effects"].values()
        if set([e["factors"]] if isinstance(e["factors"], str) else e["factors"]) == factors
    )


@pytest.mark.slow  # the paper-style report of a 3 x 2 design: ~10 s
def test_speed_by_rotation_example_gives_afex_with_corrections_and_pairs(tmp_path: Path) -> None:
    path = _lab_csv(tmp_path, "w3x2_2", {"speed": "speed", "rotation": "rotation"}, {})
    code, out, err = _run(
        "analyze", "--protocol", str(EXAMPLES / "speed_rotation.toml"), "--input", str(path),
        "--json", "--scale-points", "0",
    )  # fmt: skip
    assert code == 0, err
    warmth = json.loads(out)["warmth"]
    for effect, factors in (
        ("speed", {"speed"}), ("rotation", {"rotation"}), ("speed:rotation", {"speed", "rotation"}),
    ):  # fmt: skip
        theirs = _effect("w3x2_2", factors)
        for key in ("F", "df1", "df2", "p", "eta_p2", "eta_g2"):
            assert warmth[effect][key] == pytest.approx(theirs[key], rel=1e-8), (effect, key)
    for key, theirs in (("eps_gg", "eps_gg"), ("p_gg", "p_gg"), ("p_hf", "p_hf"),
                        ("mauchly_p", "mauchly_p")):  # fmt: skip
        assert warmth["speed"][key] == pytest.approx(_effect("w3x2_2", {"speed"})[theirs], rel=1e-8)
    pairs = REFERENCES["w3x2_2"]["pairs"]["speed"]
    assert [p["contrast"] for p in warmth["posthoc"]] == pairs["contrast"]
    assert [p["p_holm"] for p in warmth["posthoc"]] == pytest.approx(pairs["p_holm"], rel=1e-8)


def test_between_example_gives_afex_and_its_report(tmp_path: Path) -> None:
    path = _lab_csv(
        tmp_path,
        "w2_b2_2",
        {"group": "step_distance", "rotation": "rotation"},
        {"group": {"a": "far", "b": "near"}},
    )
    protocol = str(EXAMPLES / "step_distance_between.toml")
    code, out, err = _run("analyze", "--protocol", protocol, "--input", str(path), "--json",
                          "--scale-points", "0")  # fmt: skip
    assert code == 0, err
    warmth = json.loads(out)["warmth"]
    assert warmth["n"] == REFERENCES["w2_b2_2"]["n"]
    for effect, factors in (
        ("step_distance", {"group"}), ("rotation", {"rotation"}),
        ("step_distance:rotation", {"group", "rotation"}),
    ):  # fmt: skip
        theirs = _effect("w2_b2_2", factors)
        for key in ("F", "df1", "df2", "p", "eta_p2", "eta_g2"):
            assert warmth[effect][key] == pytest.approx(theirs[key], rel=1e-8), (effect, key)
    assert warmth["step_distance"]["kind"] == "between"
    assert warmth["step_distance:rotation"]["kind"] == "mixed"
    code, _, err = _run("analyze", "--protocol", protocol, "--input", str(path),
                        "--scale-points", "0", "--report", str(tmp_path / "out"))  # fmt: skip
    assert code == 0, err
    text = (tmp_path / "out" / "report.md").read_text()
    assert "step_distance (between: far, near); rotation (within: on, off)" in text
    assert (tmp_path / "out" / "figures" / "warmth.png").is_file()


def test_power_of_the_between_example(tmp_path: Path) -> None:
    means = tmp_path / "means.csv"
    means.write_text(
        "step_distance,rotation,mean\nfar,on,4.6\nfar,off,4.0\nnear,on,4.4\nnear,off,3.8\n"
    )
    code, out, err = _run(
        "power", "--protocol", str(EXAMPLES / "step_distance_between.toml"),
        "--cell-means", str(means), "--n", "12", "--sims", "300", "--json", "--no-progress",
    )  # fmt: skip
    assert code == 0, err
    payload = json.loads(out)
    assert payload["n_per_group"] == {"far": 12, "near": 12}
    effects = payload["effects"]
    assert list(effects) == ["step_distance", "rotation", "step_distance:rotation"]
    # A 0.6-point within effect is found far more often than a 0.2-point between one.
    assert effects["rotation"]["power"] > effects["step_distance"]["power"]
