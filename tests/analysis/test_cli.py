"""study-app analyze, export and power: output shapes, exit codes, messages; CSV and database."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pyreadstat
import pytest
from sqlmodel import Session
from typer.testing import CliRunner

from analysis.anova import rm_anova_by_measure
from analysis.dataset import StudyDataset
from study_app.cli.main import app

from .conftest import FIXTURES

runner = CliRunner()
PAPER_CSV = str(FIXTURES / "paper_like.csv")
PAPER_CSV_TEXT = (FIXTURES / "paper_like.csv").read_text()


def run(*args: str):  # type: ignore[no-untyped-def]
    return runner.invoke(app, list(args))


def test_analyze_json_has_the_issue_shape_and_full_precision() -> None:
    result = run("analyze", "--input", PAPER_CSV, "--json")
    assert result.exit_code == 0, result.output
    payload = json.loads(result.stdout)
    assert list(payload) == ["warmth", "likeability"]
    for effects in payload.values():
        assert list(effects) == ["rotation", "slide", "rotation:slide", "simple_effects"]
        for name, entry in effects.items():
            if name == "simple_effects":
                continue
            assert list(entry)[:5] == ["F", "df1", "df2", "p", "eta_p2"]
            assert {"eta_p2_ci90", "eta_g2", "omega_p2", "p_holm"} <= set(entry)
            assert (entry["df1"], entry["df2"]) == (1, 22)
            low, high = entry["eta_p2_ci90"]
            assert 0 <= low <= entry["eta_p2"] <= high <= 1
            assert entry["p"] <= entry["p_holm"] <= min(1.0, 2 * entry["p"])
    dataset = StudyDataset.from_csv(PAPER_CSV)
    table = rm_anova_by_measure(dataset.scores, within=["rotation", "slide"])
    assert payload["warmth"]["rotation"]["F"] == table.loc[0, "F"]  # exact, not rounded
    assert payload["likeability"]["slide"]["p"] == table.loc[4, "p"]
    # Holm over the two measures: warmth's slide p = .046 doubles (P3 corrected not supported).
    assert payload["warmth"]["slide"]["p_holm"] == pytest.approx(2 * table.loc[1, "p"])
    simple = payload["warmth"]["simple_effects"]
    assert [(s["effect"], s["at"]) for s in simple] == [
        ("rotation", {"slide": "off"}), ("rotation", {"slide": "on"}),
        ("slide", {"rotation": "off"}), ("slide", {"rotation": "on"}),
    ]  # fmt: skip
    first = simple[0]
    assert set(first) >= {"effect", "at", "mean_diff", "ci95", "t", "df", "p", "d_z"}
    assert first["ci95"][0] < first["mean_diff"] < first["ci95"][1] and first["df"] == 22


def test_analyze_prints_the_report_by_default() -> None:
    result = run("analyze", "-i", PAPER_CSV)
    assert result.exit_code == 0, result.output
    # Markdown with APA italics and Greek letters (docs/analysis.md).
    assert (
        "*F*(1,22) = 32.76, *p* < .001, *p*<sub>Holm</sub> < .001, *η*²<sub>p</sub> = .598, "
        "90% CI [" in result.stdout
    )
    # A CSV alone has no protocol, so no registered predictions: said, not the paper's assumed.
    assert (
        "No predictions were registered (the data came without a protocol), so none is tested "
        "here: every test in this report is exploratory." in result.stdout
    )
    assert "| P1 |" not in result.stdout and "Prediction P" not in result.stdout


def test_analyze_report_dir_and_within_intervals(tmp_path: Path) -> None:
    result = run(
        "analyze", "-i", PAPER_CSV, "--report", str(tmp_path / "r"), "--ci", "within", "--json"
    )
    assert result.exit_code == 0, result.output
    json.loads(result.stdout)  # stdout stays one JSON object
    assert (tmp_path / "r" / "report.html").is_file()
    assert (tmp_path / "r" / "figures" / "warmth.svg").is_file()
    assert "within-subject" in (tmp_path / "r" / "report.md").read_text()
    assert "report written to" in result.stderr


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("participant,rotation,warmth\nP1,on,3\n", "missing column(s) 'slide'"),
        (
            "participant,rotation,slide,warmth\nP1,on,on,3\nP1,on,off,x\nP1,off,on,3\nP1,off,off,3\n",
            "non-numeric score 'x' in column 'warmth' for participant P1",
        ),
        (
            "participant,rotation,slide,warmth\nP1,on,on,3\nP1,on,off,3\nP1,off,on,3\n",
            "participant P1 is missing condition(s): rotation off, slide off",
        ),
        (
            "participant,rotation,slide,warmth\nP1,on,on,3\nP1,on,off,8.5\nP1,off,on,3\n",
            "line 3: score 8.5 in column 'warmth' for participant P1 (rotation on, slide off) "
            "is outside the 1-7 answer scale",
        ),
    ],
)
def test_bad_files_exit_2_with_the_problem_named(
    tmp_path: Path, content: str, message: str
) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    result = run("analyze", "--input", str(path), "--json", "--strict")
    assert result.exit_code == 2
    assert message in result.stderr
    assert result.stdout == ""


def test_an_incomplete_participant_is_left_out_with_a_warning(tmp_path: Path) -> None:
    lines = PAPER_CSV_TEXT.splitlines()
    kept = [line for line in lines if not line.startswith(("P07,on,off", "P11,off,on"))]
    path = tmp_path / "lab.csv"
    path.write_text("\n".join(kept) + "\n")
    for command in (["analyze", "--json"], ["export", "--out", str(tmp_path / "out")]):
        result = run(*command, "--input", str(path))
        assert result.exit_code == 0, result.output
        assert (
            "warning: lab.csv: 2 participant(s) without a row for every condition, left out of "
            "every measure's ANOVA: P07 (rotation on, slide off); P11 (rotation off, slide on)"
        ) in result.stderr
    payload = json.loads(run("analyze", "--input", str(path), "--json").stdout)
    assert payload["warmth"]["rotation"]["df2"] == 20  # 23 - 2 participants, minus 1
    assert run("analyze", "--input", str(path), "--strict").exit_code == 2


def test_bad_options_exit_2(tmp_path: Path) -> None:
    assert run("analyze", "-i", str(tmp_path / "none.csv")).exit_code == 2
    result = run("analyze", "-i", PAPER_CSV, "--ci", "bootstrap")
    assert result.exit_code == 2 and "--ci must be one of" in result.stderr
    assert run("analyze", "-i", PAPER_CSV, "--factor", "speed").exit_code == 2


def test_missing_cells_warn_on_stderr() -> None:
    result = run(
        "analyze", "-i", str(FIXTURES / "with_missing.csv"), "--json", "--scale-points", "0"
    )
    assert result.exit_code == 0
    assert "warning: comfort: 1 participant(s) dropped listwise" in result.stderr
    payload = json.loads(result.stdout)
    assert payload["comfort"]["rotation"]["df2"] == 7 and payload["safety"]["rotation"]["df2"] == 8


def test_three_level_factors_add_the_correction() -> None:
    result = run(
        "analyze", "-i", str(FIXTURES / "three_level.csv"), "--json", "--scale-points", "0",
        "--factor", "speed=slow,medium,fast", "--factor", "rotation=off,on",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    speed = json.loads(result.stdout)["comfort"]["speed"]
    assert speed["df1"] == 2 and speed["eps_gg"] == pytest.approx(0.5568, abs=1e-4)
    assert speed["p"] < 0.05 < speed["p_gg"]


def test_help_texts_explain_the_options() -> None:
    for command, words in [
        ("analyze", ["--input", "--json", "--report", "--ci", "Cousineau-Morey"]),
        ("export", ["--out", ".sav", "codebook"]),
        ("power", ["--sims", "--effects", "--pilot", "--plot", "noncentral F"]),
    ]:
        result = run(command, "--help")
        assert result.exit_code == 0
        for word in words:
            assert word in result.stdout, (command, word)


def test_export_from_csv(tmp_path: Path) -> None:
    result = run("export", "--input", PAPER_CSV, "--out", str(tmp_path / "x"), "--json")
    assert result.exit_code == 0, result.output
    files = json.loads(result.stdout)["files"]
    assert {"scores_wide.sav", "codebook.md", "scores_long.csv"} <= set(files)
    assert all(Path(p).is_file() for p in files.values())


def test_power_json_and_plot(tmp_path: Path) -> None:
    plot = tmp_path / "power.png"
    result = run(
        "power", "--n", "23", "--sims", "2000", "--search-sims", "300", "--max-n", "60",
        "--json", "--plot", str(plot), "--seed", "5", "--no-progress",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    payload = json.loads(result.stdout)
    warmth = payload["measures"]["warmth"]["rotation"]
    # The default effects are bias-adjusted (omega_p^2 from F = 32.76), and the output says so.
    assert warmth["eta_p2"] == pytest.approx(31.76 / 55.76) and warmth["power"] > 0.99
    assert "omega" in payload["source"]
    assert set(warmth["n_for_power"]) == {"0.8", "0.9", "0.95"}
    assert payload["measures"]["likeability"]["slide"]["n_for_power"]["0.8"]["simulated"] is None
    assert plot.read_bytes()[:4] == b"\x89PNG"


def test_power_observed_paper_effects_are_named_post_hoc() -> None:
    result = run(
        "power", "--sims", "500", "--search-sims", "200", "--max-n", "50", "--json",
        "--paper-effects", "observed", "--no-progress",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    payload = json.loads(result.stdout)
    assert payload["measures"]["warmth"]["slide"]["eta_p2"] == 0.168
    assert "post-hoc" in payload["source"]
    bad = run("power", "--paper-effects", "guess", "--sims", "100")
    assert bad.exit_code == 2 and "--paper-effects" in bad.stderr


def test_power_with_effects_and_pilot() -> None:
    result = run(
        "power", "--n", "30", "--sims", "2000", "--search-sims", "300",
        "--effects", "rotation=.2,slide:rotation=.05", "--continuous", "--json", "--no-progress",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    effects = json.loads(result.stdout)["measures"]["dv"]
    assert effects["slide"]["eta_p2"] == 0.0 and effects["rotation:slide"]["eta_p2"] == 0.05
    rotation = effects["rotation"]
    assert abs(rotation["power"] - rotation["power_analytic"]) < 4 * rotation["mc_se"] + 0.005
    pilot = run("power", "--pilot", PAPER_CSV, "--sims", "1000", "--search-sims", "200",
                "--max-n", "40", "--json", "--no-progress")  # fmt: skip
    assert pilot.exit_code == 0, pilot.output
    assert json.loads(pilot.stdout)["source"].startswith("pilot")


def test_power_refuses_bad_effects() -> None:
    result = run("power", "--effects", "rotation=1.5", "--sims", "100")
    assert result.exit_code == 2 and "[0, 1)" in result.stderr
    result = run("power", "--effects", "speed=.1", "--sims", "100")
    assert result.exit_code == 2 and "EFFECT=ETA_P2" in result.stderr


def test_power_text_output() -> None:
    result = run("power", "--sims", "500", "--search-sims", "200", "--max-n", "50", "--no-progress")
    assert result.exit_code == 0, result.output
    assert "warmth       rotation" in result.stdout and ">50" in result.stdout


# ----------------------------------------------------------------------------- the database


def _fill_study(url: str) -> None:
    from sqlmodel import select

    from study_app.db import make_engine
    from study_app.models import ItemAnswer, QuestionnaireResponse
    from study_app.protocol import load_protocol
    from study_app.questionnaires.instruments import select_items
    from study_app.services import participants as participant_service
    from study_app.services.studies import current_study, ensure_study
    from study_app.settings import DEFAULT_PROTOCOL_PATH

    rng = np.random.default_rng(0)
    engine = make_engine(url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(DEFAULT_PROTOCOL_PATH))
        db.commit()
        study = current_study(db=db)
        assert study is not None
        for number in range(1, 9):
            participant = participant_service.enrol(
                db=db,
                study=study,
                code=f"P{number:02d}",
                age=None if number == 3 else 20 + number,  # P03 did not give an age
                gender="female" if number % 2 else "male",
            )
            db.flush()
            person = rng.normal(0, 0.8)
            for session in participant_service.sessions_of(db=db, participant_id=participant.id):
                if number == 8 and session.position == 4:
                    continue  # one participant without a fourth session: listwise
                rotation_on = session.condition_levels["rotation"] == "on"
                response = QuestionnaireResponse(
                    session_id=session.id,
                    token=f"t{session.id}",
                    item_order_seed=1,
                    status="submitted",
                )
                db.add(response)
                db.flush()
                for item in select_items(subscales=["warmth", "likeability"]):
                    value = 4 + person + (1.2 if rotation_on else 0) + rng.normal(0, 0.7)
                    db.add(
                        ItemAnswer(
                            response_id=response.id,
                            instrument_id=item.instrument_id,
                            subscale_id=item.subscale,
                            item_id=item.id,
                            value=int(np.clip(round(value), 1, 7)),
                        )
                    )
        excluded = participant_service.enrol(db=db, study=study, code="P09")
        db.flush()
        participant_service.exclude(db=db, participant_id=excluded.id, reason="sensor issue")
        db.commit()
        assert db.exec(select(QuestionnaireResponse)).first() is not None
    engine.dispose()


def test_analyze_and_export_from_the_database(sqlite_url: str, tmp_path: Path) -> None:
    _fill_study(sqlite_url)
    result = run("analyze", "--database", sqlite_url, "--json")
    assert result.exit_code == 0, result.output
    payload = json.loads(result.stdout)
    assert set(payload) == {"warmth", "likeability"}
    assert payload["warmth"]["rotation"]["df2"] == 6  # 7 complete participants
    assert payload["warmth"]["rotation"]["p"] < 0.01
    assert "P08" in result.stderr  # dropped listwise, loudly

    report = run("analyze", "--database", sqlite_url, "--report", str(tmp_path / "report"))
    assert report.exit_code == 0, report.output
    markdown = (tmp_path / "report" / "report.md").read_text()
    assert "P09: sensor issue" in markdown
    assert "| rosas | warmth | all | 6 |" in markdown  # alpha from the item answers
    assert "P1" in markdown and "rotation on > off" not in markdown  # the protocol's predictions
    assert "| P1 | Participants will rate as warmer" in markdown

    exported = run("export", "--database", sqlite_url, "--out", str(tmp_path / "export"), "--json")
    assert exported.exit_code == 0, exported.output
    # The wide .sav carries what a between/order analysis in SPSS needs: order, demographics,
    # each condition's session position, read back by pyreadstat with their labels.
    wide, meta = pyreadstat.read_sav(str(tmp_path / "export" / "scores_wide.sav"))
    assert list(wide.columns[:5]) == ["participant", "order", "condition_order", "age", "gender"]
    people = wide.set_index("participant")
    assert people.loc["P01", "age"] == 21 and math.isnan(people.loc["P03", "age"])
    assert people.loc["P02", "gender"] == "male" and "P09" not in people.index  # excluded
    labels = meta.column_names_to_labels
    assert labels["age"] == "Age (years)" and labels["order"].startswith("Order group")
    assert meta.variable_measure["gender"] == "nominal" and meta.variable_measure["age"] == "scale"
    assert people["condition_order"].str.count(" > ").eq(3).all()
    sessions = pd.read_csv(tmp_path / "export" / "sessions.csv")
    assert len(sessions) >= 8 * 4 - 1
    for session in sessions.itertuples():  # "rotation on, slide off" -> its wide column
        levels = dict(part.split(" ") for part in session.condition.split(", "))
        column = "session_" + "_".join(f"{f}_{levels[f]}" for f in ("rotation", "slide"))
        assert people.loc[session.participant, column] == session.session_position
        assert labels[column] == f"Session position of {session.condition} (1 = first)"
    codebook = json.loads((tmp_path / "export" / "codebook.json").read_text())
    assert codebook["protocol_hash"] and len(codebook["items"]) == 11
    assert codebook["participants"]["excluded"] == [
        {"participant": "P09", "reason": "sensor issue"}
    ]


def test_analyze_without_a_database_fails_without_creating_one(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'none.db'}"
    result = run("analyze", "--database", url)
    assert result.exit_code == 2 and "no database at" in result.stderr
    assert not (tmp_path / "none.db").exists()


def test_analyze_without_a_study_fails_clearly(sqlite_url: str) -> None:
    result = run("analyze", "--database", sqlite_url)
    assert result.exit_code == 2 and "no study in the database" in result.stderr
    assert run("analyze", "--database", sqlite_url, "--study-id", "5").exit_code == 2
