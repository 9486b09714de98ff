"""The report: paper-style sentences, predictions, reliability, checks, files."""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import pytest

from analysis.dataset import StudyDataset
from analysis.report import (
    Prediction,
    build_report,
    predictions_sentence,
    render_html,
    render_markdown,
    report_html_fragment,
    result_sentences,
    write_report,
)

from .conftest import FIXTURES


def test_the_paper_like_report_reads_like_the_paper(paper_like: StudyDataset) -> None:
    report = build_report(paper_like)
    warmth, likeability = report.measures
    text = result_sentences(warmth)
    assert text.startswith(
        "Repeated-measures ANOVA of warmth shows a significant effect of rotation"
    )
    # The paper's numbers, each eta_p^2 with its 90% CI (noncentral F; checked against R's
    # effectsize in test_effect_sizes.py).
    assert "(F(1,22) = 32.76, p < .001, eta_p^2 = .598, 90% CI [" in text
    # .168 as printed: F = 4.46 with .168 needs F in [4.455, 4.4582) (eta_p^2 = F / (F + 22));
    # the fixture's F is 4.4582 (make_fixtures.py).
    assert "of slide (F(1,22) = 4.46, p = .046, eta_p^2 = .168, 90% CI [.002, .398])" in text
    assert (
        "The interaction rotation x slide is not significant "
        "(F(1,22) = 0.74, p = .398, eta_p^2 = .033, 90% CI [0, " in text
    )
    like = result_sentences(likeability)
    assert (
        "No significant effect was observed for slide (F(1,22) = 0.04, p = .847, eta_p^2 = .002"
        in like
    )
    assert "(F(1,22) = 0.01, p = .938, eta_p^2 < .001, 90% CI [0, " in like
    # With the report's correction, each test also gives its Holm p over the two measures, and
    # "significant" follows that p: slide's .046 is .093 after Holm, not significant.
    corrected = result_sentences(warmth, correction="holm")
    assert (
        "No significant effect was observed for slide (F(1,22) = 4.46, p = .046, p_Holm = .093, "
        "eta_p^2 = .168" in corrected
    )
    assert "shows a significant effect of rotation (F(1,22) = 32.76, p < .001, p_Holm" in corrected


def test_simple_effects_follow_only_a_significant_corrected_interaction(
    paper_like: StudyDataset,
) -> None:
    report = build_report(paper_like, robustness=False)
    text = render_markdown(report, figure_dir=None)
    # Neither measure's interaction is significant: no simple-effects table, a sentence instead.
    assert "Simple effects (paired t tests" not in text
    assert (
        text.count(
            "Simple effects are not examined: the interaction is not significant after "
            "Holm's correction"
        )
        == 2
    )
    assert "p (uncorrected)" not in text
    assert len(report.measures[0].simple_effects) == 4  # still computed, for results.json


def test_predictions_p1_to_p3_supported_p4_not(paper_like: StudyDataset) -> None:
    report = build_report(paper_like)
    status = dict(zip(report.predictions["id"], report.predictions["status"], strict=True))
    assert status == {
        "P1": "supported",
        "P2": "supported",
        "P3": "supported",
        "P4": "not supported",
    }
    assert predictions_sentence(report.predictions) == (
        "Predictions P1, P2 and P3 are supported; P4 is not supported."
    )
    p1 = report.predictions.set_index("id").loc["P1"]
    assert "rotation on M = " in p1["evidence"] and p1["p"] < 0.001


def test_a_significant_effect_in_the_wrong_direction_is_not_support(
    paper_like: StudyDataset,
) -> None:
    wrong = [{"id": "X1", "dv": "warmth", "effect": "rotation", "direction": "off > on"}]
    row = build_report(paper_like, predictions=wrong).predictions.iloc[0]
    assert row["status"] == "not supported" and "opposite" in row["evidence"]


def test_protocol_style_predictions_are_accepted(paper_like: StudyDataset) -> None:
    # study_app.protocol.Prediction objects: direction "on > off" without the factor name.
    specs = [
        SimpleNamespace(id="P1", dv="warmth", effect="rotation", direction="on > off", text="t"),
        SimpleNamespace(id="P9", dv="comfort", effect="rotation", direction="on > off", text=""),
        {"id": "P5", "dv": "warmth", "effect": "rotation:slide", "direction": "on > off"},
    ]
    table = build_report(paper_like, predictions=specs).predictions.set_index("id")
    assert table.loc["P1", "status"] == "supported"
    assert table.loc["P9", "status"] == "not tested"
    assert table.loc["P5", "status"] == "not supported"  # interaction p = .398
    with pytest.raises(ValueError, match="not like 'on > off'"):
        Prediction("P", "warmth", "rotation", "more").expected_order()
    with pytest.raises(ValueError, match="lacks"):
        Prediction.coerce({"id": "P"})


def test_greenhouse_geisser_is_used_when_sphericity_fails() -> None:
    dataset = StudyDataset.from_csv(
        FIXTURES / "three_level.csv",
        factors={"speed": ["slow", "medium", "fast"], "rotation": ["off", "on"]},
    )
    report = build_report(dataset, predictions=[])
    text = result_sentences(report.measures[0])
    # Uncorrected p = .023 would be significant; corrected p = .051 is not.
    assert "shows no significant effect of speed (F(1.11,14.48) = 4.39, p = .051" in text
    assert "or of rotation (F(1,13) = 1.53, p = .239" in text
    assert "Greenhouse-Geisser corrected, epsilon = .557" in text
    markdown = render_markdown(report)
    assert "| Mauchly W | p (Mauchly) | GG epsilon | p (GG) |" in markdown
    assert predictions_sentence(report.predictions) == "No predictions."


def test_reliability_and_exclusions_appear_when_present(
    paper_like_with_items: StudyDataset,
) -> None:
    report = build_report(paper_like_with_items, ci="within")
    assert set(report.reliability["subscale"]) == {"warmth", "likeability"}
    markdown = render_markdown(report)
    assert "| rosas | warmth | all | 6 | 92 |" in markdown
    assert "Excluded before the analysis (2): P24: sensor issue; P25: sensor issue" in markdown
    assert "95% within-subject CI" in markdown
    assert report.measures[0].descriptives["ci"].eq("within").all()


def test_missing_cells_are_reported(paper_like: StudyDataset) -> None:
    scores = paper_like.scores.copy()
    scores.loc[(scores["participant"] == "P05") & (scores["measure"] == "warmth"), "score"] = [
        1.0,
        float("nan"),
        2.0,
        3.0,
    ]
    dataset = StudyDataset(scores=scores, factors=paper_like.factors, protocol_hash="h")
    report = build_report(dataset)  # no warning: the report says it
    assert report.measures[0].dropped == {"P05": ["rotation off, slide on"]}
    assert report.measures[0].n == 22 and report.measures[1].n == 23
    assert "left out (listwise): P05" in result_sentences(report.measures[0])


def test_write_report_files(paper_like_with_items: StudyDataset, tmp_path: Path) -> None:
    written = write_report(paper_like_with_items, out_dir=tmp_path / "report")
    assert set(written) == {
        "report.md", "report.html", "results.json", "figures/warmth.png", "figures/warmth.svg",
        "figures/likeability.png", "figures/likeability.svg",
        "figures/warmth_qq.png", "figures/warmth_qq.svg",
        "figures/likeability_qq.png", "figures/likeability_qq.svg",
    }  # fmt: skip
    html = written["report.html"].read_text()
    assert html.startswith("<!DOCTYPE html>") and 'src="figures/warmth.svg"' in html
    assert "<i>F</i>(1,22) = 32.76, <i>p</i> &lt; .001" in html
    assert 'class="supported"' in html and 'class="not-supported"' in html
    assert (
        "![Warmth (RoSAS): means per condition](figures/warmth.png)"
        in written["report.md"].read_text()
    )
    results = json.loads(written["results.json"].read_text())
    assert results["protocol_hash"] == paper_like_with_items.protocol_hash
    rotation = results["measures"]["warmth"]["anova"][0]
    assert rotation["effect"] == "rotation" and rotation["F"] == pytest.approx(32.76, abs=0.005)
    assert written["figures/warmth.png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_dashboard_fragment_embeds_svg_figures_as_images(paper_like: StudyDataset) -> None:
    import base64
    import re

    fragment = report_html_fragment(paper_like)
    assert fragment.startswith('<section class="analysis-report">')
    # A means figure and a residuals' Q-Q plot per measure, each an SVG data URI: inline SVG
    # markup would carry matplotlib's style attributes, which the dashboard's CSP refuses.
    sources = re.findall(r'<img src="data:image/svg\+xml;base64,([^"]+)"', fragment)
    assert len(sources) == 4 and "<svg" not in fragment and "style=" not in fragment
    assert all(base64.b64decode(s).lstrip().startswith(b"<svg") for s in sources)
    assert "<!DOCTYPE" not in fragment
    assert "<html" not in render_html(build_report(paper_like), standalone=False)


def test_predictions_come_only_from_the_protocol(paper_like: StudyDataset) -> None:
    # The fixture carries protocols/senft2020.toml's P1-P4, as the database loader attaches them.
    assert list(build_report(paper_like).predictions["id"]) == ["P1", "P2", "P3", "P4"]
    # The same data without a protocol: no predictions, said, and no empty table.
    bare = StudyDataset.from_csv(FIXTURES / "paper_like.csv")
    no_protocol = build_report(bare, robustness=False)
    assert no_protocol.predictions.empty
    said = "No predictions were registered (the data came without a protocol)"
    markdown, page = render_markdown(no_protocol), render_html(no_protocol)
    section = markdown.split("## Predictions")[1].split("## Robustness")[0]
    assert said in section and "|" not in section and not re.search(r"\bP[1-4]\b", markdown)
    assert said in page and "<th>prediction</th>" not in page
    # A protocol that registers none says so in its own words.
    empty = build_report(replace(bare, predictions=()), robustness=False)
    assert "(the protocol has no [[predictions]])" in render_markdown(empty)
    # Without predictions every measure of an effect is one family (exploratory): Holm over 2.
    rotation = [m.anova.set_index("effect").loc["rotation"] for m in no_protocol.measures]
    smaller, larger = sorted(rotation, key=lambda row: row["p"])
    assert smaller["p_holm"] == pytest.approx(min(1.0, 2 * smaller["p"]), rel=1e-12)
    # No second copy of the paper's predictions anywhere in the analysis package.
    import analysis

    root = Path(analysis.__file__).parent
    assert not any("warmer a robot" in f.read_text() for f in root.rglob("*.py"))


def test_a_measure_label_keeps_its_acronym_in_the_sentence(paper_like: StudyDataset) -> None:
    from dataclasses import replace

    labelled = replace(paper_like, measure_labels={"warmth": "Warmth (RoSAS)"})
    warmth = build_report(labelled).measures[0]
    assert result_sentences(warmth).startswith("Repeated-measures ANOVA of warmth (RoSAS) shows")


def test_a_mixed_model_that_did_not_converge_is_marked_not_read_as_agreement(
    paper_like_with_items: StudyDataset,
) -> None:
    report = build_report(paper_like_with_items)
    mixed = report.measures[0].mixed
    assert mixed.attrs["converged"] and mixed.attrs["df_method"] == "Satterthwaite"
    assert "t tests with Satterthwaite df, as lmerTest" in render_markdown(report)
    assert "agrees with the ANOVA" in render_markdown(report)
    mixed.attrs["converged"] = False
    text = render_markdown(report)
    assert "did not converge, so its estimates are not a check of the ANOVA" in text
    warmth = text.split("Linear mixed model")[1].split("Linear mixed model")[0]
    assert "agrees with the ANOVA" not in warmth


def test_a_significant_corrected_interaction_shows_its_simple_effects() -> None:
    import numpy as np
    import pandas as pd

    rng = np.random.default_rng(11)
    rows = []
    for p in range(12):
        for r in ("off", "on"):
            for s in ("off", "on"):
                crossed = 2.0 if (r == "on") == (s == "on") else 0.0  # a strong interaction
                rows += [
                    {"participant": f"p{p}", "rotation": r, "slide": s, "measure": m,
                     "condition": f"rotation {r}, slide {s}",
                     "score": 3 + crossed + rng.normal(0, 0.3)}
                    for m in ("warmth", "likeability")
                ]  # fmt: skip
    dataset = StudyDataset(
        scores=pd.DataFrame(rows),
        factors={"rotation": ("off", "on"), "slide": ("off", "on")},
        protocol_hash="x",
        protocol_name="interaction",
    )
    text = render_markdown(build_report(dataset, robustness=False), figure_dir=None)
    assert text.count("Simple effects (paired t tests") == 2
    assert "| p (uncorrected) | p_Holm (within family) |" in text.replace("*", "")
    assert "Simple effects are not examined" not in text


def test_constant_responders_are_flagged(paper_like: StudyDataset) -> None:
    import dataclasses

    scores = paper_like.scores.copy()
    same = (scores["measure"] == "warmth") & scores["participant"].isin(["P03", "P11"])
    scores.loc[same, "score"] = 4.0
    report = build_report(dataclasses.replace(paper_like, scores=scores), robustness=False)
    text = render_markdown(report, figure_dir=None)
    assert "2 participant(s) gave the same score in every condition (P03, P11)" in text
    measures = report.to_json_dict()["measures"]
    assert measures["warmth"]["constant_responders"] == ["P03", "P11"]
    assert measures["likeability"]["constant_responders"] == []


def test_the_correction_family_comes_from_the_predictions_not_the_csv_columns(
    paper_like: StudyDataset,
) -> None:
    import dataclasses

    import pandas as pd

    extra = paper_like.scores[paper_like.scores["measure"] == "warmth"].copy()
    extra["measure"] = "comfort"
    extra["score"] = extra["score"].sample(frac=1, random_state=1).to_numpy()
    widened = dataclasses.replace(paper_like, scores=pd.concat([paper_like.scores, extra]))
    plain, more = build_report(paper_like), build_report(widened)
    for before, after in zip(plain.measures, more.measures[:2], strict=True):
        # P1-P4 test rotation and slide on warmth and likeability: comfort does not join them.
        for effect in ("rotation", "slide"):
            row = after.anova.set_index("effect").loc[effect]
            assert row["p_holm"] == before.anova.set_index("effect").loc[effect, "p_holm"]
    comfort = more.measures[2].anova.set_index("effect")
    assert comfort.loc["rotation", "p_holm"] == comfort.loc["rotation", "p"]  # exploratory
    # No prediction names the interaction: all three measures are its one family.
    from analysis.corrections import adjust_p

    interaction = [m.anova.set_index("effect").loc["rotation:slide"] for m in more.measures]
    expected = adjust_p([r["p"] for r in interaction], "holm")
    assert [r["p_holm"] for r in interaction] == pytest.approx(list(expected), rel=1e-12)


def test_the_report_package_keeps_its_names_in_small_modules() -> None:
    """analysis/report.py became a package of one-job modules; what other code imports from
    ``analysis.report`` still resolves, and no module grows back into the old 1.8k lines."""
    import analysis.report as package

    for name in package.__all__:
        assert getattr(package, name) is not None, name
    folder = Path(package.__file__).parent
    sizes = {p.name: len(p.read_text().splitlines()) for p in folder.glob("*.py")}
    assert len(sizes) >= 10 and max(sizes.values()) < 400, sizes
