"""``study-app sweep``: grids of scenarios x robot parameters x seeds, one row per run.

- ``spec.py``: the sweep file (TOML), validated, expanded into cells with stable hashes;
- ``cells.py``: one cell -> one run (``sim.run.simulate``) -> one flat row, a pure function;
- ``executors.py``: serial, a local process pool (the default), or Ray tasks in batches;
- ``store.py``: runs.parquet, people.parquet, manifest.json, checkpoints for ``--resume``;
- ``summary.py``: plots (each metric against each axis, mean and 95 % CI) and summary.md.

Format and examples in docs/sweep.md.
"""
