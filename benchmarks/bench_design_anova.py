"""Benchmark: the general (any design) ANOVA per simulated study, and what power runs cost.

    .venv/bin/python benchmarks/bench_design_anova.py [--studies 300] [--repeats 5] [--json]

For four designs (the paper's 2 x 2 within at N = 23; 3 x 2 within at N = 24; 2 x 2 x 2 within
at N = 24; 3 within x 3 between at 12 per group) times :func:`analysis.design_anova.anova_arrays`
on ``--studies`` simulated studies (the arrays the power simulation passes, no pandas), median of
``--repeats`` runs, per study; the 2 x 2 also against the vectorised
:func:`analysis.fast_anova.rm_anova_2x2` on the same studies (their F must agree to 1e-9: exit
code 1 otherwise), and one run of :func:`analysis.design_power.design_power` per design (1,000
studies, the time a lab waits for ``power --protocol --sims 1000``). Times are wall-clock medians
on the shared machine.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time

import numpy as np

from analysis.design_anova import anova_arrays
from analysis.design_data import between_groups, within_cells
from analysis.design_power import DesignPowerModel, design_power
from analysis.design_spec import AnalysisDesign

ONOFF = ["off", "on"]
SPEED = ["slow", "normal", "fast"]
DESIGNS = {
    "2x2 within, N=23": (AnalysisDesign.of({"rotation": ONOFF, "slide": ONOFF}), 23),
    "3x2 within, N=24": (AnalysisDesign.of({"speed": SPEED, "rotation": ONOFF}), 24),
    "2x2x2 within, N=24": (
        AnalysisDesign.of({"rotation": ONOFF, "slide": ONOFF, "pause": ONOFF}),
        24,
    ),
    "3 within x 3 between, 12/group": (
        AnalysisDesign.of({"speed": SPEED}, {"step": ["short", "medium", "long"]}),
        12,
    ),
}


def _model(design: AnalysisDesign) -> DesignPowerModel:
    groups, cells = len(between_groups(design)), len(within_cells(design))
    means = 4.0 + 0.1 * np.arange(groups * cells).reshape(groups, cells)
    return DesignPowerModel(design, means, sd=1.0, correlation=0.5)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--studies", type=int, default=300, help="studies timed per design")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per design")
    parser.add_argument("--power-sims", type=int, default=1000, help="studies of the power run")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)

    from analysis.design_power import simulate_scores
    from analysis.fast_anova import rm_anova_2x2

    rng = np.random.default_rng(0)
    rows = {}
    worst_difference = 0.0
    for name, (design, n_group) in DESIGNS.items():
        model = _model(design)
        sizes = [n_group] * len(between_groups(design))
        studies = [simulate_scores(model, sizes, rng) for _ in range(args.studies)]
        times = []
        for _ in range(args.repeats):
            started = time.perf_counter()
            results = [anova_arrays(y, group, design) for y, group in studies]
            times.append((time.perf_counter() - started) / args.studies)
        row = {"per_study_ms": statistics.median(times) * 1e3}
        if name.startswith("2x2 within"):
            stacked = np.stack([y for y, _ in studies]).reshape(args.studies, n_group, 2, 2)
            fast_times = []
            for _ in range(args.repeats):
                started = time.perf_counter()
                fast = rm_anova_2x2(stacked)
                fast_times.append((time.perf_counter() - started) / args.studies)
            ours = np.array([[r.F for r in rs] for rs in results])
            worst_difference = float(np.max(np.abs(ours - fast.F) / np.abs(fast.F)))
            row["vectorised_2x2_per_study_ms"] = statistics.median(fast_times) * 1e3
            row["ratio_to_vectorised"] = row["per_study_ms"] / row["vectorised_2x2_per_study_ms"]
        started = time.perf_counter()
        design_power(model, n_per_group=n_group, n_sims=args.power_sims, seed=1)
        row["power_run_s"] = time.perf_counter() - started
        rows[name] = row
    payload = {
        "studies": args.studies,
        "repeats": args.repeats,
        "power_sims": args.power_sims,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "designs": rows,
        "largest_relative_F_difference_2x2": worst_difference,
    }
    if args.json:
        print(json.dumps(payload))
    else:
        for name, row in rows.items():
            extra = (
                f"; vectorised 2x2 {row['vectorised_2x2_per_study_ms']:.4f} ms "
                f"(ratio {row['ratio_to_vectorised']:.0f})"
                if "ratio_to_vectorised" in row
                else ""
            )
            print(
                f"{name:<32} {row['per_study_ms']:.3f} ms per study{extra}; "
                f"power with {args.power_sims} studies {row['power_run_s']:.2f} s"
            )
        print(f"largest relative F difference (2x2, vs vectorised): {worst_difference:.1e}")
    return 1 if worst_difference > 1e-9 else 0


if __name__ == "__main__":
    sys.exit(main())
