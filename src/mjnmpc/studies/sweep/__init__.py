"""Scenario sweeps: a base scenario, varied fields, many runs on a process pool or a Dask cluster.

A sweep file (TOML)::

    name = "fuzzy-vs-fixed"
    base = "paper-on-path"          # a bundled scenario or a .toml path (relative to this file)
    seed = 0                        # the random draws are made up front from this seed
    draws = 100                     # random draws (0: none)
    set = ["duration=56.0"]         # overrides for every run (optional)

    [random]                        # one value per draw, for each field
    "obstacles.0.centre" = { uniform = [[0.55, -0.3, -0.25], [0.8, 0.3, 0.25]] }
    "obstacles.0.radius" = { uniform = [0.03, 0.06] }

    [grid]                          # the cartesian product of these, for each draw
    "controller.Np" = [5, 10]

    [[settings]]                    # labelled override sets, each run once per draw x grid point
    label = "fixed R=0.8"
    set = ['controller.kind="fixed"', "controller.R=0.8"]

(and ``keep_logs = true`` to keep every run's log; the schema is `mjnmpc.studies.sweep.spec.SweepFile`.)

Every run is ``draw x grid point x setting``; its id is stable (``d0007-g01-s2``), its result a
JSON file written atomically to ``OUT/runs/`` (with ``keep_logs``, also its ``log.npz``,
``metrics.json`` and ``plant.mjb.gz`` in ``OUT/runs/RUN_ID/``, written by the process that
runs the sweep), so a killed sweep resumed with the same command finishes only the missing runs. A run that fails (an invalid draw, a crash in the worker) is
recorded with its error, never fatal. ``OUT/results.csv`` has one row per run: its parameters
and its metrics. The executor is any ``concurrent.futures``-style executor: a local process pool
by default, ``Client(address).get_executor()`` of Dask's distributed scheduler with
``--scheduler``; both run the same function on the same inputs, so they give the same table
(timing columns aside).

The spec, its schema and its runs: `mjnmpc.studies.sweep.spec`; running them:
`mjnmpc.studies.sweep.run`; the paired summary: `mjnmpc.studies.sweep.summary`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "SweepFile": "mjnmpc.studies.sweep.spec",
    "SweepSpec": "mjnmpc.studies.sweep.spec",
    "bundled_sweeps": "mjnmpc.studies.sweep.spec",
    "check_sweep": "mjnmpc.studies.sweep.spec",
    "expand": "mjnmpc.studies.sweep.spec",
    "load_sweep": "mjnmpc.studies.sweep.spec",
    "run_key": "mjnmpc.studies.sweep.spec",
    "sweep_json_schema": "mjnmpc.studies.sweep.spec",
    "validate_sweep": "mjnmpc.studies.sweep.spec",
    "TIMING_COLUMNS": "mjnmpc.studies.sweep.run",
    "main_progress": "mjnmpc.studies.sweep.run",
    "run_one": "mjnmpc.studies.sweep.run",
    "run_sweep": "mjnmpc.studies.sweep.run",
    "write_table": "mjnmpc.studies.sweep.run",
    "plot_summary": "mjnmpc.studies.sweep.summary",
    "summarize": "mjnmpc.studies.sweep.summary",
}
__all__ = [
    "SweepFile",
    "SweepSpec",
    "TIMING_COLUMNS",
    "bundled_sweeps",
    "check_sweep",
    "expand",
    "load_sweep",
    "main_progress",
    "plot_summary",
    "run_key",
    "run_one",
    "run_sweep",
    "summarize",
    "sweep_json_schema",
    "validate_sweep",
    "write_table",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.studies.sweep.run import (
        TIMING_COLUMNS,
        main_progress,
        run_one,
        run_sweep,
        write_table,
    )
    from mjnmpc.studies.sweep.spec import (
        SweepFile,
        SweepSpec,
        bundled_sweeps,
        check_sweep,
        expand,
        load_sweep,
        run_key,
        sweep_json_schema,
        validate_sweep,
    )
    from mjnmpc.studies.sweep.summary import plot_summary, summarize
