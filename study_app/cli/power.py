"""``study-app power``: Monte Carlo power of the 2 x 2 within design, with Likert items."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

import typer

from study_app.cli._common import EXIT_FAILURE, fail, print_json
from study_app.cli.analyze import help_text


def parse_effects(text: str, *, factor_names: tuple[str, str]) -> dict[str, float]:
    """``"rotation=.598,slide=.168,rotation:slide=.033"`` -> partial eta squared per effect."""
    a, b = factor_names
    allowed = {a, b, f"{a}:{b}", f"{b}:{a}"}
    effects: dict[str, float] = {}
    for part in text.split(","):
        name, sep, value = part.partition("=")
        name = name.strip()
        if not sep or name not in allowed:
            fail(
                f"--effects: {part.strip()!r} is not EFFECT=ETA_P2 with EFFECT in {a}, {b}, {a}:{b}"
            )
        try:
            eta = float(value)
        except ValueError:
            fail(f"--effects: {value.strip()!r} is not a number")
        if not 0 <= eta < 1:
            fail(f"--effects: partial eta squared must be in [0, 1), got {eta}")
        effects[f"{a}:{b}" if name == f"{b}:{a}" else name] = eta
    return effects


class _ProgressBar:
    """One line on stderr, redrawn in place: ``power  [#####-----]  50%  warmth N=40``."""

    def __init__(self, *, enabled: bool, width: int = 30) -> None:
        self.enabled = enabled
        self.width = width
        self._last = 0.0

    def __call__(self, stage: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if done < total and now - self._last < 0.1:
            return
        self._last = now
        filled = int(self.width * done / max(total, 1))
        bar = "#" * filled + "-" * (self.width - filled)
        sys.stderr.write(f"\rpower  [{bar}] {100 * done / max(total, 1):3.0f}%  {stage:<24}")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * (self.width + 40) + "\r")
            sys.stderr.flush()


def _n_value(value: Any) -> int | None:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    return int(value)


def power_command(
    n: int = typer.Option(23, "--n", min=3, help="Participants per simulated study."),
    sims: int = typer.Option(10_000, "--sims", min=100, help="Simulated studies at --n."),
    effects: str | None = typer.Option(
        None,
        "--effects",
        help="Population partial eta squared per effect, e.g. 'rotation=.57,slide=.126' (an "
        "effect left out is 0). Default: the paper's warmth and likeability results, as "
        "--paper-effects says.",
    ),
    paper_effects: str = typer.Option(
        "omega",
        "--paper-effects",
        help="Without --effects/--pilot: 'omega' (default) takes the paper's F values as "
        "partial omega squared, bias-adjusted (slide .126); 'observed' takes its printed "
        "eta_p^2 (slide .168) as population values, which is post-hoc power and optimistic.",
    ),
    pilot: Path | None = typer.Option(
        None,
        "--pilot",
        help="Pilot CSV (participant, rotation, slide, one column per measure): simulate by "
        "resampling its participants instead of from effect sizes. Its observed effects are "
        "optimistic estimates of the true ones.",
    ),
    items: int = typer.Option(6, "--items", min=1, help="Items of the scale (with --effects)."),
    scale_points: int = typer.Option(7, "--scale-points", min=2, help="Answer scale points."),
    mean: float = typer.Option(4.0, "--mean", help="Mean answer (with --effects)."),
    sd: float = typer.Option(
        1.1, "--sd", min=0.01, help="SD of a condition's score across participants."
    ),
    correlation: float = typer.Option(
        0.5, "--correlation", min=0.0, max=0.99, help="Correlation between a person's conditions."
    ),
    item_noise: float = typer.Option(
        0.8, "--item-noise", min=0.0, help="SD of one answer around the person's score."
    ),
    continuous: bool = typer.Option(
        False,
        "--continuous",
        help="Simulate normal scores instead of item answers (matches the noncentral F exactly).",
    ),
    alpha: float = typer.Option(0.05, "--alpha", min=0.0001, max=0.5, help="Significance level."),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulation (results reproducible)."),
    search_sims: int = typer.Option(
        2_000,
        "--search-sims",
        min=100,
        help="Simulated studies per N while searching the N needed.",
    ),
    max_n: int = typer.Option(
        500,
        "--max-n",
        min=10,
        help="Largest N searched; beyond it the N needed is reported as null.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the results as one JSON object."),
    plot: Path | None = typer.Option(
        None, "--plot", help="Write power against N to this file (.png or .svg).", metavar="FILE"
    ),
    progress: bool | None = typer.Option(
        None,
        "--progress/--no-progress",
        help="Progress bar on stderr (default: when stderr is a terminal).",
    ),
    protocol: Path | None = typer.Option(
        None,
        "--protocol",
        help="Power of this protocol's design (any within and between factors) instead of the "
        "paper's 2 x 2: simulates studies from --cell-means, --sd, --correlation (Likert "
        "--items unless --continuous) and runs the general ANOVA on each; --n is then the "
        "participants per between group.",
        metavar="FILE",
    ),
    cell_means: Path | None = typer.Option(
        None,
        "--cell-means",
        help="With --protocol: CSV of the assumed population means, a column per factor id "
        "and 'mean', one row per cell of the design (within x between).",
        metavar="FILE",
    ),
) -> None:
    """Monte Carlo power of the 2 x 2 within-participant ANOVA (rotation x slide).

    Simulates --sims studies of --n participants who answer Likert items (so floor and ceiling
    effects are real), from effects given as partial eta squared (default: the paper's) or by
    resampling a pilot data set, and runs each study's ANOVA vectorised. Reports the power per
    effect (with its Monte Carlo standard error), the analytic power of the noncentral F as a
    check, and the N needed for 80/90/95% power: simulated (from a power curve calibrated by a
    simulation next to the answer, with its Monte Carlo standard error) and analytic. The
    paper's effects are bias-adjusted by default (partial omega squared from its F values).
    """
    from analysis.power import (
        EFFECT_ESTIMATE_TEXT,
        EffectEstimate,
        LikertModel,
        MeasureSpec,
        PowerSettings,
        analytic_curve,
        paper_measures,
        pilot_array,
        power_curve,
        power_rows,
    )

    if protocol is not None:
        from study_app.cli._power_design import protocol_power

        if effects is not None or pilot is not None:
            fail("--protocol takes --cell-means, not --effects or --pilot")
        protocol_power(
            protocol_path=protocol,
            cell_means_path=cell_means,
            n=n,
            sims=sims,
            sd=sd,
            correlation=correlation,
            items=None if continuous else items,
            scale_points=scale_points,
            item_noise=item_noise,
            alpha=alpha,
            seed=seed,
            as_json=as_json,
            progress=_ProgressBar(enabled=sys.stderr.isatty() if progress is None else progress),
        )
        return
    if cell_means is not None:
        fail("--cell-means needs --protocol")
    try:
        estimate = EffectEstimate(paper_effects)
    except ValueError:
        fail(f"--paper-effects must be 'omega' or 'observed', got {paper_effects!r}")

    factor_names = ("rotation", "slide")
    settings = PowerSettings(
        n_participants=n,
        n_sims=sims,
        alpha=alpha,
        likert=not continuous,
        search_sims=search_sims,
        n_max=max_n,
        factor_names=factor_names,
    )
    measures: list[MeasureSpec] | None = None
    pilot_scores = None
    source = f"paper: {EFFECT_ESTIMATE_TEXT[estimate]}"
    if pilot is not None:
        if effects is not None:
            fail("give either --effects or --pilot, not both")
        from analysis.dataset import StudyDataset

        if not pilot.is_file():
            fail(f"no such file: {pilot}")
        try:
            dataset = StudyDataset.from_csv(pilot)
        except ValueError as exc:
            fail(str(exc))
        pilot_scores = {
            m: pilot_array(dataset.scores, measure=m, factors=dataset.factors)
            for m in dataset.measures
        }
        source = f"pilot {pilot} ({len(dataset.participants)} participants)"
    elif effects is not None:
        try:
            model = LikertModel(
                n_items=items,
                scale_points=scale_points,
                grand_mean=mean,
                condition_sd=sd,
                within_correlation=correlation,
                item_noise_sd=item_noise,
            )
        except ValueError as exc:
            fail(str(exc))
        measures = [
            MeasureSpec(
                name="dv", effects=parse_effects(effects, factor_names=factor_names), model=model
            )
        ]
        source = "effects given with --effects"
    else:
        measures = list(paper_measures(estimate))

    bar = _ProgressBar(enabled=sys.stderr.isatty() if progress is None else progress)
    started = time.perf_counter()
    try:
        rows, simulators = power_rows(
            measures, settings=settings, seed=seed, pilot=pilot_scores, progress=bar
        )
        curve = None
        if plot is not None:
            import pandas as pd

            table = pd.DataFrame(rows)
            table.attrs["simulators"] = simulators
            finite = [
                v
                for column in table.columns
                if column.startswith("n_for_") and column.count("_") == 2
                for v in table[column]
                if _n_value(v) is not None
            ]
            top = int(min(max([*finite, n * 2]) * 1.15, max_n))
            grid = sorted(set(_grid(4, top, 16)) | {n})
            curve = power_curve(table, n_values=grid, sims=search_sims, alpha=alpha)
            lines = analytic_curve(table, n_values=range(3, top + 1), alpha=alpha)
    except ValueError as exc:
        bar.close()
        fail(str(exc))
    bar.close()
    elapsed = time.perf_counter() - started

    if plot is not None and curve is not None:
        from analysis.plots import plot_power_curve

        figure = plot_power_curve(curve, lines=lines, alpha=alpha, targets=settings.targets)
        try:
            plot.parent.mkdir(parents=True, exist_ok=True)
            figure.savefig(plot, dpi=200)
        except (OSError, ValueError) as exc:
            fail(f"cannot write the plot {plot}: {exc}", code=EXIT_FAILURE)

    designs = sum(sim.designs_simulated for sim in simulators.values())
    payload = _payload(
        rows, settings=settings, seed=seed, source=source, elapsed_s=elapsed, designs=designs
    )
    if plot is not None:
        payload["plot"] = str(plot)
    if as_json:
        print_json(payload)
        return
    typer.echo(_text(payload))


def _grid(low: int, high: int, count: int) -> list[int]:
    """About ``count`` integers from ``low`` to ``high``, spaced geometrically (dense at small N,
    where large effects change fastest)."""
    if high <= low:
        return [low]
    ratio = (high / low) ** (1 / (count - 1))
    return sorted({int(round(low * ratio**i)) for i in range(count)} | {high})


def _payload(
    rows: list[dict[str, Any]],
    *,
    settings: Any,
    seed: int,
    source: str,
    elapsed_s: float,
    designs: int,
) -> dict[str, Any]:
    measures: dict[str, Any] = {}
    for row in rows:
        entry = {
            "eta_p2": row["eta_p2"],
            "power": row["power"],
            "mc_se": row["mc_se"],
            "power_analytic": row["power_analytic"],
            "n_for_power": {
                f"{t:g}": {
                    "simulated": _n_value(row[f"n_for_{t:g}"]),
                    "mc_se": row[f"n_for_{t:g}_mc_se"],
                    "analytic": _n_value(row[f"n_for_{t:g}_analytic"]),
                    "note": row[f"n_for_{t:g}_note"],
                }
                for t in settings.targets
            },
        }
        measures.setdefault(row["measure"], {})[row["effect"]] = entry
    return {
        "n": settings.n_participants,
        "sims": settings.n_sims,
        "search_sims": settings.search_sims,
        "alpha": settings.alpha,
        "seed": seed,
        "likert_items": settings.likert,
        "source": source,
        "max_n": settings.n_max,
        "measures": measures,
        "designs_simulated": designs,
        "elapsed_s": elapsed_s,
    }


def _n_text(entry: dict[str, Any], max_n: int) -> str:
    simulated, analytic = entry["simulated"], entry["analytic"]
    if simulated is None:
        text = "-" if analytic is None else f">{max_n}"
    elif entry["mc_se"] is not None:
        text = f"{simulated}±{entry['mc_se']:.0f}" if entry["mc_se"] >= 1 else f"{simulated}"
    else:
        text = str(simulated)
    return f"{text} ({analytic if analytic is not None else '-'})"


def _text(payload: dict[str, Any]) -> str:
    targets = list(next(iter(next(iter(payload["measures"].values())).values()))["n_for_power"])
    lines = [
        f"Power of the 2 x 2 within ANOVA at N = {payload['n']} ({payload['sims']} simulated "
        f"studies, alpha = {payload['alpha']:g}, "
        f"{'Likert items' if payload['likert_items'] else 'continuous scores'})",
        f"Effects: {payload['source']}",
        "",
        f"{'measure':<12} {'effect':<15} {'eta_p2':>7} {'power':>13} {'analytic':>9}  "
        + "  ".join(f"{'N ' + str(round(float(t) * 100)) + '%':>14}" for t in targets),
    ]
    for measure, effects in payload["measures"].items():
        for effect, entry in effects.items():
            cells = [f"{_n_text(entry['n_for_power'][t], payload['max_n']):>14}" for t in targets]
            lines.append(
                f"{measure:<12} {effect:<15} {entry['eta_p2']:>7.4f} "
                f"{entry['power']:>7.3f}±{entry['mc_se']:.3f} {entry['power_analytic']:>9.3f}  "
                + "  ".join(cells)
            )
    lines += [
        "",
        "Power ± its Monte Carlo SE. N columns: simulated ± its Monte Carlo SE (analytic "
        "noncentral F); '-' no effect to detect; '>max' beyond --max-n (not simulated when the "
        "analytic N is beyond it).",
        f"{payload['designs_simulated']} designs simulated; elapsed {payload['elapsed_s']:.1f} s",
    ]
    return "\n".join(lines)


def register(app: typer.Typer) -> None:
    app.command("power", help=help_text(power_command.__doc__))(power_command)
