"""``study-app power --protocol FILE --cell-means FILE``: power of the protocol's design."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import typer

from study_app.cli._common import fail, print_json


def protocol_power(
    *,
    protocol_path: Path,
    cell_means_path: Path | None,
    n: int,
    sims: int,
    sd: float,
    correlation: float,
    items: int | None,
    scale_points: int,
    item_noise: float,
    alpha: float,
    seed: int,
    as_json: bool,
    progress: Any,
) -> None:
    """Simulate the protocol's design from the cell means file and print the power per effect."""
    import pandas as pd

    from analysis.design_data import between_groups, within_cells
    from analysis.design_power import DesignPowerModel, cell_means_from_table, design_power
    from study_app.cli._analyze_design import load_protocol_design, number

    _, design = load_protocol_design(protocol_path)
    cells = len(between_groups(design)) * len(within_cells(design))
    template = f"columns {', '.join(design.names)}, mean; one row per cell ({cells} rows)"
    if cell_means_path is None:
        fail(f"--protocol needs --cell-means FILE.csv with the assumed means: {template}")
    if not cell_means_path.is_file():
        fail(f"no such file: {cell_means_path}")
    try:
        table = pd.read_csv(cell_means_path, dtype=str, keep_default_na=False)
        means = cell_means_from_table(table, design)
        model = DesignPowerModel(
            design,
            means,
            sd=sd,
            correlation=correlation,
            items=items,
            scale_points=scale_points,
            item_noise_sd=item_noise,
        )
    except ValueError as exc:
        fail(f"{cell_means_path}: {exc} ({template})")
    started = time.perf_counter()
    try:
        result = design_power(
            model,
            n_per_group=n,
            n_sims=sims,
            alpha=alpha,
            seed=seed,
            progress=lambda done, total: progress("simulating", done, total),
        )
    except ValueError as exc:
        progress.close()
        fail(str(exc))
    progress.close()
    payload = {
        "protocol": str(protocol_path),
        "cell_means": str(cell_means_path),
        "n_per_group": result.attrs["n_per_group"],
        "n": int(result["n"].iloc[0]),
        "sims": sims,
        "alpha": alpha,
        "seed": seed,
        "sd": sd,
        "correlation": correlation,
        "likert_items": items,
        "effects": {
            row["effect"]: {
                "kind": row["kind"],
                "power": number(row["power"]),
                "power_gg": number(row["power_gg"]),
                "mc_se": number(row["mc_se"]),
                "df1": number(row["df1"]),
                "df2": number(row["df2"]),
            }
            for row in result.to_dict(orient="records")
        },
        "elapsed_s": time.perf_counter() - started,
    }
    if as_json:
        print_json(payload)
        return
    groups = ", ".join(f"{g}: {k}" for g, k in payload["n_per_group"].items())
    groups = f" ({groups})" if design.between else ""
    lines = [
        f"Power of the design of {protocol_path} at N = {payload['n']}{groups}; {sims} "
        f"simulated studies, alpha = {alpha:g}, "
        f"{f'{items} Likert items' if items else 'continuous scores'}, SD {sd:g}, "
        f"correlation {correlation:g}",
        "",
        f"{'effect':<28} {'kind':<8} {'power':>13} {'power (GG)':>11}",
    ]
    for effect, entry in payload["effects"].items():
        gg = "" if entry["power_gg"] is None else f"{entry['power_gg']:.3f}"
        lines.append(
            f"{effect:<28} {entry['kind']:<8} {entry['power']:>7.3f}±{entry['mc_se']:.3f} {gg:>11}"
        )
    lines += [
        "",
        "Power ± its Monte Carlo SE: the share of simulated studies with p < alpha in the "
        "general ANOVA (afex's); power (GG): with the Greenhouse-Geisser correction, for "
        "within effects with more than two levels.",
        f"elapsed {payload['elapsed_s']:.1f} s",
    ]
    typer.echo("\n".join(lines))
