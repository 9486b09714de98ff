"""Benchmark: the vectorised 2 x 2 within ANOVA against a loop of pingouin.rm_anova.

    .venv/bin/python benchmarks/bench_anova.py [--sims 10000] [--n 23] [--loop 300] [--json]

Simulates ``--sims`` studies of ``--n`` participants once. The vectorised ANOVA
(:func:`analysis.fast_anova.rm_anova_2x2`) runs on all of them, ``--repeats`` times; pingouin
runs on the first ``--loop`` studies one by one (their long DataFrames are built beforehand, so
only the ANOVA is timed) and its median time per study is extrapolated to ``--sims`` studies.
Reports the medians, the speedup ratio and the largest F difference between the two on the
studies both analysed (exit code 1 if they differ by more than 1e-9). Goals: the vectorised
ANOVA (F, eta_p^2, eta_G^2 of every study) under 10 ms for 10,000 studies of N = 23, >= 1000x
pingouin. The p values are computed on first use (the regularised incomplete beta costs more
than the ANOVA; a power analysis needs only F against the critical F): their time is reported
apart. Times are wall-clock medians (the machine is shared: also the CPU time of the process).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
import warnings

import numpy as np
import pandas as pd


def simulate(*, n_sims: int, n: int, seed: int) -> np.ndarray:
    """Scores ``(n_sims, n, 2, 2)``: participant effects, a rotation effect, noise."""
    rng = np.random.default_rng(seed)
    scores = rng.normal(4.0, 1.0, size=(n_sims, n, 2, 2))
    scores += rng.normal(0.0, 0.8, size=(n_sims, n, 1, 1))
    scores[:, :, 1, :] += 0.5
    return scores


def long_table(study: np.ndarray) -> pd.DataFrame:
    n = study.shape[0]
    participant, a, b = np.meshgrid(np.arange(n), [0, 1], [0, 1], indexing="ij")
    return pd.DataFrame(
        {
            "participant": participant.ravel(),
            "rotation": np.where(a.ravel() == 1, "on", "off"),
            "slide": np.where(b.ravel() == 1, "on", "off"),
            "score": study.ravel(),
        }
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sims", type=int, default=10_000, help="simulated studies")
    parser.add_argument("--n", type=int, default=23, help="participants per study")
    parser.add_argument("--loop", type=int, default=300, help="studies run through pingouin")
    parser.add_argument("--repeats", type=int, default=7, help="timed runs of the vectorised ANOVA")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)

    import pingouin as pg

    from analysis.fast_anova import rm_anova_2x2

    scores = simulate(n_sims=args.sims, n=args.n, seed=args.seed)

    vector_times = []
    cpu_times = []
    for _ in range(args.repeats):
        started, started_cpu = time.perf_counter(), time.process_time()
        fast = rm_anova_2x2(scores)
        vector_times.append(time.perf_counter() - started)
        cpu_times.append(time.process_time() - started_cpu)
    vector_median = statistics.median(vector_times)
    cpu_median = statistics.median(cpu_times)
    p_times = []
    for _ in range(args.repeats):
        fresh = rm_anova_2x2(scores)
        started = time.perf_counter()
        _ = fresh.p
        p_times.append(time.perf_counter() - started)
    p_median = statistics.median(p_times)

    loop = min(args.loop, args.sims)
    tables = [long_table(scores[s]) for s in range(loop)]
    loop_times = []
    loop_f = np.empty((loop, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pingouin's pandas deprecations
        for s, table in enumerate(tables):
            started = time.perf_counter()
            result = pg.rm_anova(
                data=table, dv="score", within=["rotation", "slide"], subject="participant"
            )
            loop_times.append(time.perf_counter() - started)
            loop_f[s] = result["F"].to_numpy()
    per_study = statistics.median(loop_times)
    loop_extrapolated = per_study * args.sims
    max_f_difference = float(np.max(np.abs(loop_f - fast.F[:loop])))
    # Relative to max(1, F): near F = 0 an absolute 1e-13 is all the precision there is.
    max_f_relative = float(np.max(np.abs(loop_f - fast.F[:loop]) / np.maximum(1.0, loop_f)))

    report = {
        "sims": args.sims,
        "n": args.n,
        "vectorised_median_s": vector_median,
        "vectorised_per_study_us": vector_median / args.sims * 1e6,
        "vectorised_cpu_median_s": cpu_median,
        "p_values_median_s": p_median,
        "goal_vectorised_s": 0.010,
        "pingouin_studies_timed": loop,
        "pingouin_median_per_study_ms": per_study * 1e3,
        "pingouin_extrapolated_s": loop_extrapolated,
        "speedup": loop_extrapolated / vector_median,
        "max_abs_f_difference": max_f_difference,
        "max_rel_f_difference": max_f_relative,
        "goal_speedup": 1000,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pingouin": pg.__version__,
    }
    if args.json:
        print(json.dumps(report))
    else:
        print(
            f"vectorised: {report['vectorised_median_s'] * 1e3:.1f} ms for {args.sims} studies "
            f"of N = {args.n} (median of {args.repeats}; "
            f"{report['vectorised_per_study_us']:.2f} us per study; goal < 10 ms; CPU time "
            f"{cpu_median * 1e3:.1f} ms); "
            f"p values on first use: {p_median * 1e3:.1f} ms more\n"
            f"pingouin.rm_anova loop: {report['pingouin_median_per_study_ms']:.2f} ms per study "
            f"(median of {loop}), {loop_extrapolated:.1f} s extrapolated to {args.sims}\n"
            f"speedup: {report['speedup']:.0f}x (goal >= 1000x)\n"
            f"largest F difference: {max_f_difference:.2e} (relative to max(1, F): "
            f"{max_f_relative:.2e})"
        )
    return 0 if max_f_relative <= 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
