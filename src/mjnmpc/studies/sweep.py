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

(and ``keep_logs = true`` to keep every run's log; the schema is `mjnmpc.scenario.schema.SweepFile`.)

Every run is ``draw x grid point x setting``; its id is stable (``d0007-g01-s2``), its result a
JSON file written atomically to ``OUT/runs/`` (with ``keep_logs``, also its ``log.npz``,
``metrics.json`` and ``plant.mjb.gz`` in ``OUT/runs/RUN_ID/``, written by the process that
runs the sweep), so a killed sweep resumed with the same command finishes only the missing runs. A run that fails (an invalid draw, a crash in the worker) is
recorded with its error, never fatal. ``OUT/results.csv`` has one row per run: its parameters
and its metrics. The executor is any ``concurrent.futures``-style executor: a local process pool
by default, ``Client(address).get_executor()`` of Dask's distributed scheduler with
``--scheduler``; both run the same function on the same inputs, so they give the same table
(timing columns aside).
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import sys
import threading
import time
from concurrent.futures import as_completed
from pathlib import Path

import numpy as np

from mjnmpc.errors import ConfigError, MjnmpcError, UnknownKeyError, unknown_key
from mjnmpc.files import atomic_write

__all__ = [
    "SweepSpec",
    "load_sweep",
    "expand",
    "check_sweep",
    "run_sweep",
    "summarize",
    "TIMING_COLUMNS",
]

# A run with one of these statuses did not finish for reasons of its own (a worker killed, the
# sweep interrupted): a resumed sweep runs it again. Every other status is a result.
RETRY_STATUSES = ("crashed", "interrupted")
# A run whose worker died (a BrokenProcessPool) is tried this many times in all, on a rebuilt
# pool; a run that kills its worker every time is then recorded as crashed.
MAX_ATTEMPTS = 3
REQUIRED_COLUMNS = (
    "id",
    "draw",
    "setting",
    "status",
    "rms_tracking_error_m",
    "rms_tracking_error_away_m",
    "collisions",
    "min_clearance_m",
)

TIMING_COLUMNS = (
    "wall_time_s",
    "realtime_factor",
    "solve_median_ms",
    "solve_p95_ms",
    "solve_max_ms",
)
METRIC_COLUMNS = (
    "status",
    "rms_tracking_error_m",
    "max_tracking_error_m",
    "rms_tracking_error_away_m",
    "rms_tracking_error_near_m",
    "min_clearance_m",
    "min_clearance_time_s",
    "collisions",
    "solver_failures",
    "invalid_commands",
    "samples",
    "sim_time_s",
)


class SweepSpec:
    """A validated sweep file (the schema is `mjnmpc.scenario.schema.SweepFile`).

    Attributes:
        name, description: Labels.
        base: The base scenario: a bundled name or a path (resolved against the spec's folder).
        seed: Seed of the random draws (made up front).
        draws: Number of random draws (0: none; [random] needs >= 1).
        common: Overrides for every run (the spec's ``set``).
        random: field -> ``{"uniform": [lo, hi]}``, ``{"choice": [...]}`` or ``{"normal": [mean, sd]}``.
        grid: field -> values (their cartesian product, for every draw).
        settings: ``[{"label", "set"}, ...]``: each run once per draw x grid point.
        keep_logs: Also write each run's log, metrics and plant to ``OUT/runs/RUN/``.
    """

    def __init__(self, data: dict, base_dir: Path) -> None:
        from mjnmpc.scenario.parse import bundled_scenarios
        from mjnmpc.scenario.schema import validate_sweep

        doc = validate_sweep(data)
        self.name = doc.name
        self.description = doc.description
        base = doc.base
        if base not in bundled_scenarios():
            p = Path(base)
            base = str(p if p.is_absolute() else base_dir / p)
        self.base = base
        self.seed = doc.seed
        self.draws = doc.draws
        self.common = list(doc.set)
        self.random = {f: d.model_dump() for f, d in doc.random.items()}
        self.grid = dict(doc.grid)
        self.settings = [s.model_dump() for s in doc.settings]
        self.keep_logs = doc.keep_logs


def bundled_sweeps() -> dict[str, Path]:
    """Names and paths of the sweep specs shipped with the package (``mjnmpc/sweeps``)."""
    from importlib import resources

    root = resources.files("mjnmpc.studies") / "sweeps"
    return {Path(str(p)).stem: Path(str(p)) for p in root.iterdir() if str(p).endswith(".toml")}


def load_sweep(path: str | Path | SweepSpec) -> SweepSpec:
    """Read a sweep file: a path, or the name of a bundled sweep (``mjnmpc/sweeps``); a
    `SweepSpec` is returned as it is."""
    if isinstance(path, SweepSpec):
        return path
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover
        import tomli as tomllib
    bundled = bundled_sweeps()
    p = bundled.get(str(path), Path(path))
    if not p.is_file():
        raise ConfigError("SPEC", str(path), f"a sweep .toml file or one of {sorted(bundled)}")
    from mjnmpc.scenario.parse import MAX_FILE_BYTES

    if p.stat().st_size > MAX_FILE_BYTES:
        raise ConfigError("SPEC", str(p), f"a TOML file of at most {MAX_FILE_BYTES >> 20} MB")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(
            "SPEC", str(p), f"a readable TOML file ({str(exc).splitlines()[0]})"
        ) from None
    return SweepSpec(data, p.parent)


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(round(float(v), 12))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    raise ConfigError("sweep value", v, "a number, string, boolean or list")


def _draw(rng, kind, arg):
    if kind == "uniform":
        lo, hi = np.asarray(arg[0], float), np.asarray(arg[1], float)
        v = lo + (hi - lo) * rng.random(lo.shape)
    elif kind == "normal":
        mu, sd = np.asarray(arg[0], float), np.asarray(arg[1], float)
        v = mu + sd * rng.standard_normal(mu.shape)
    else:
        v = arg[int(rng.integers(len(arg)))]
    return v.tolist() if isinstance(v, np.ndarray) else v


def expand(spec: SweepSpec) -> list[dict]:
    """Every run of the sweep: ``{"id", "setting", "params", "overrides"}``, in a fixed order."""
    rng = np.random.default_rng(spec.seed)
    draws = [
        {f: _draw(rng, *next(iter(d.items()))) for f, d in spec.random.items()}
        for _ in range(max(spec.draws, 1))
    ]
    keys = list(spec.grid)
    points = [dict(zip(keys, vals)) for vals in itertools.product(*(spec.grid[k] for k in keys))]
    runs = []
    for di, draw in enumerate(draws):
        for gi, point in enumerate(points):
            for si, setting in enumerate(spec.settings):
                params = {**draw, **point}
                over = (
                    list(spec.common)
                    + [f"{k}={_toml(v)}" for k, v in params.items()]
                    + list(setting.get("set", []))
                )
                runs.append(
                    {
                        "id": f"d{di:04d}-g{gi:02d}-s{si}",
                        "draw": di,
                        "setting": setting["label"],
                        "params": params,
                        "overrides": over,
                    }
                )
    return runs


def _resolved(base: str):
    """The base scenario's data and path, read once (`run_keys`)."""
    from mjnmpc.scenario.parse import _read

    return _read(base)


def run_key(data: dict, path: Path, overrides: list[str]) -> str:
    """The identity of a run: a hash of its full resolved scenario (the base's data with the
    run's overrides applied, and the base file). A resumed sweep reuses a result only when its
    key is the same, so an edited spec (another ``set``, seed or grid) reruns what it changes."""
    from mjnmpc.scenario.parse import apply_overrides

    try:
        resolved = apply_overrides(data, overrides)
    except MjnmpcError as exc:  # recorded as invalid by the run itself
        resolved = {"error": str(exc), "overrides": list(overrides)}
    text = json.dumps({"base": str(path), "scenario": resolved}, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def check_sweep(spec: SweepSpec, runs: list[dict] | None = None) -> None:
    """Refuse, before any run, a spec that cannot work (every run would be invalid): a base that
    is not a valid scenario, overrides in ``set`` or a setting's ``set`` that make it invalid,
    and grid or random fields the scenario does not have (a misspelled key). A draw's own values
    may still make single runs invalid (a start posture inside a drawn obstacle): those are
    results, recorded per run."""
    import warnings

    from mjnmpc.scenario.parse import load_scenario

    runs = expand(spec) if runs is None else runs

    def load(overrides):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_scenario(spec.base, overrides)

    try:
        load([])
    except MjnmpcError as exc:
        raise ConfigError("base", spec.base, f"a valid scenario ({exc})") from None
    try:
        load(spec.common)
    except MjnmpcError as exc:
        raise ConfigError(
            "set", spec.common, f"overrides giving a valid scenario ({exc})"
        ) from None
    firsts = {}
    for r in runs:
        firsts.setdefault(r["setting"], r)
    for i, setting in enumerate(spec.settings):
        try:
            load(list(spec.common) + list(setting.get("set", [])))
        except MjnmpcError as exc:
            raise ConfigError(
                f"settings[{i}].set",
                setting.get("set", []),
                f"overrides giving a valid scenario ({exc})",
            ) from None
        first = firsts.get(setting["label"])
        if first is None:
            continue
        try:
            load(first["overrides"])
        except ConfigError as exc:
            if not isinstance(exc, UnknownKeyError) and exc.field != "--set":
                continue  # this draw's values: a result of the sweep, not a spec error
            # the grid or random field that brought the unknown key (the first that names it)
            named = [
                (t, k)
                for t in ("grid", "random")
                for k in getattr(spec, t)
                if str(exc.value) in k.split(".") or str(exc.value) == k
            ]
            table, key = named[0] if named else ("grid/random", [*spec.grid, *spec.random])
            raise ConfigError(
                f'{table}."{key}"' if named else table,
                key if not named else exc.value,
                f"a field of the scenario ({exc})",
            ) from None


def _worker_init(parent: int) -> None:
    """A worker dies with the sweep's process: on Linux the kernel kills it (PR_SET_PDEATHSIG)
    when the parent dies, even by SIGKILL; everywhere a watchdog thread exits once the parent
    is gone (the worker is re-parented). Otherwise killed sweeps leave workers, and their
    resource tracker, running for good."""
    import signal

    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover - no libc prctl
            pass
    if os.getppid() != parent:  # the parent died before the death signal was armed
        os._exit(1)

    def watch():
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="mjnmpc-parent-watch").start()


def run_one(base: str, run: dict, keep_log: bool = False) -> dict:
    """One run (in a worker): its parameters and metrics, or the error that stopped it, and
    the scenario's warnings (one line each). With ``keep_log`` the record also carries the
    `mjnmpc.sim.loop.RunResult` (key ``"result"``) for the caller to write."""
    import io
    import warnings
    from contextlib import redirect_stdout

    from mjnmpc.scenario.parse import load_scenario
    from mjnmpc.sim.loop import simulate

    out = {"id": run["id"], "draw": run["draw"], "setting": run["setting"], "params": run["params"]}
    t0 = time.perf_counter()
    caught: list = []
    try:
        with redirect_stdout(io.StringIO()), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = simulate(load_scenario(base, run["overrides"]))
        out["metrics"] = res.metrics
        out["error"] = ""
        if keep_log:
            out["result"] = res
    except MjnmpcError as exc:
        out["metrics"] = {"status": "invalid"}
        out["error"] = str(exc)
    except Exception as exc:  # a crash is recorded, not fatal
        out["metrics"] = {"status": "crashed"}
        out["error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    out["warnings"] = [" ".join(str(w.message).split()) for w in caught]
    out["worker_wall_s"] = time.perf_counter() - t0
    return out


def _row(rec: dict) -> dict:
    m = rec.get("metrics", {})
    row = {"id": rec["id"], "draw": rec["draw"], "setting": rec["setting"]}
    for k, v in sorted(rec["params"].items()):
        row[f"param:{k}"] = json.dumps(v)
    for k in METRIC_COLUMNS:
        row[k] = m.get(k, "")
    st = m.get("solve_time_ms", {})
    row.update(
        {
            "wall_time_s": m.get("wall_time_s", ""),
            "realtime_factor": m.get("realtime_factor", ""),
            "solve_median_ms": st.get("median", ""),
            "solve_p95_ms": st.get("p95", ""),
            "solve_max_ms": st.get("max", ""),
            "error": rec.get("error", ""),
        }
    )
    return row


def _records(out: Path) -> dict[str, dict]:
    """The run records in ``OUT/runs/``, by id (a damaged file is left out: rerun)."""
    recs = {}
    for p in sorted((Path(out) / "runs").glob("*.json")):
        try:
            rec = json.loads(p.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(rec, dict) and rec.get("id") == p.stem:
            recs[p.stem] = rec
    return recs


def write_table(out: Path, runs: list[dict] | None = None) -> Path:
    """``OUT/results.csv`` from the finished runs' JSON, sorted by run id: those of ``runs``
    (with their current keys) when given, else every record."""
    recs = _records(out)
    if runs is not None:
        recs = {
            r["id"]: recs[r["id"]]
            for r in runs
            if r["id"] in recs and recs[r["id"]].get("key") == r.get("key")
        }
    rows = [_row(r) for _, r in sorted(recs.items())]
    cols = []
    for r in rows:
        cols.extend(c for c in r if c not in cols)

    def write(tmp):
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=cols)
            w.writeheader()
            w.writerows(rows)

    return atomic_write(out / "results.csv", write)


def _executor(workers: int, scheduler: str | None):
    if scheduler:
        try:
            from dask.distributed import Client
        except ImportError:
            raise ConfigError(
                "--scheduler",
                scheduler,
                "a Dask scheduler, with dask[distributed] installed (pip install 'mjnmpc[sweep]')",
            ) from None
        try:
            client = Client(scheduler, timeout="10s")
        except Exception as exc:
            raise ConfigError(
                "--scheduler", scheduler, f"a reachable Dask scheduler ({str(exc).splitlines()[0]})"
            ) from None
        return client.get_executor(), client.close
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ex = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    return ex, lambda: ex.shutdown(wait=True, cancel_futures=True)


def _kill_workers(executor) -> None:
    """Stop a local pool's workers now (an interrupted sweep must not wait for their runs)."""
    for proc in list((getattr(executor, "_processes", None) or {}).values()):
        try:
            proc.kill()
        except (OSError, AttributeError):
            pass
    try:
        executor.shutdown(wait=False, cancel_futures=True)
    except Exception:  # pragma: no cover - a broken pool
        pass


class _Lock:
    """An exclusive lock on ``OUT/.sweep.lock`` (flock: released by the kernel when the process
    dies, so a killed sweep never leaves a stale lock). A second sweep on the same directory
    would do every run twice: it is refused in one line instead."""

    def __init__(self, out: Path) -> None:
        self.path = out / ".sweep.lock"
        self.fh = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return self
        self.fh = open(self.path, "a+")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.seek(0)
            who = self.fh.read().strip() or "?"
            self.fh.close()
            self.fh = None
            raise ConfigError(
                "--out",
                str(self.path.parent),
                f"a directory no other sweep is running in (pid {who} holds {self.path.name})",
            ) from None
        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(str(os.getpid()))
        self.fh.flush()
        return self

    def __exit__(self, *exc):
        if self.fh is not None:
            self.fh.close()  # closing the file releases the lock


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    executor=None,
    progress=None,
    keep_logs: bool | None = None,
) -> dict:
    """Run the missing runs of ``spec`` into ``out``; returns a summary of this invocation.

    ``keep_logs`` (default: the spec's) also writes each run's ``log.npz``, ``metrics.json``
    and ``plant.mjb.gz`` to ``out/runs/RUN_ID/``, so that ``mjnmpc plot`` and ``mjnmpc render``
    work on it; runs finished by an earlier invocation are not rerun for it."""
    out = Path(out)
    runs = expand(spec)
    try:
        data, path = _resolved(spec.base)
    except MjnmpcError as exc:
        raise ConfigError(
            "base", spec.base, f"a bundled scenario or a readable .toml file ({exc})"
        ) from None
    for r in runs:
        r["key"] = run_key(data, path, r["overrides"])
    check_sweep(spec, runs)  # a spec that cannot work fails here, in one line, before any run
    from mjnmpc.runlog.write import check_writable

    check_writable(out / "runs", "--out")
    with _Lock(out):
        try:
            return _run_locked(
                spec,
                out,
                runs,
                workers=workers,
                scheduler=scheduler,
                executor=executor,
                progress=progress,
                keep_logs=keep_logs,
            )
        except OSError as exc:  # a full or failing disk: each record is atomic, a rerun resumes
            import errno

            from mjnmpc.errors import OutputError

            if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EACCES):
                raise

            raise OutputError(
                "--out",
                str(out),
                f"a location that takes the sweep's files "
                f"({exc.strerror or type(exc).__name__}; the runs recorded so far "
                "are kept: rerun to resume)",
            ) from None


def _run_locked(spec, out, runs, *, workers, scheduler, executor, progress, keep_logs) -> dict:
    # the manifest names the sweep: another sweep's directory is refused; this sweep's runs are
    # matched by their keys, so an edited spec (draws, seed, set, grid) reruns what changed
    manifest = {"name": spec.name, "base": spec.base, "runs": len(runs), "seed": spec.seed}
    mpath = out / "sweep.json"
    if mpath.is_file():
        try:
            old = json.loads(mpath.read_text())
        except (OSError, ValueError):
            old = {}
        if not isinstance(old, dict) or old.get("name") != spec.name:
            name = old.get("name") if isinstance(old, dict) else None
            raise ConfigError(
                "--out", str(out), f"a new directory or one of this same sweep ({name!r} is there)"
            )
    atomic_write(mpath, lambda tmp: Path(tmp).write_text(json.dumps(manifest, indent=2)))
    recs = _records(out)
    done = {
        r["id"]
        for r in runs
        if r["id"] in recs
        and recs[r["id"]].get("key") == r["key"]
        and recs[r["id"]].get("metrics", {}).get("status") not in RETRY_STATUSES
    }
    todo = [r for r in runs if r["id"] not in done]
    say = progress or (lambda msg: None)
    say(f"{spec.name}: {len(runs)} runs, {len(done)} already done, {len(todo)} to run")
    t0 = time.perf_counter()
    counts = {"completed": 0, "failed": 0, "invalid": 0, "crashed": 0, "interrupted": 0}
    keep = spec.keep_logs if keep_logs is None else keep_logs
    own = executor is None  # a pool of our own can be rebuilt when a worker dies
    close = None
    attempts = {r["id"]: 0 for r in todo}
    finished = 0

    def record(rec, r):
        nonlocal finished
        rec["key"] = r["key"]
        result = rec.pop("result", None)
        if result is not None:  # written here, not in the worker: a Dask worker's disk
            from mjnmpc.runlog.write import write_outputs  # may not be ours

            run_dir = out / "runs" / rec["id"]
            run_dir.mkdir(parents=True, exist_ok=True)
            write_outputs(result, run_dir)
            rec["log_dir"] = str(run_dir.relative_to(out))
        atomic_write(
            out / "runs" / f"{rec['id']}.json",
            lambda tmp, rec=rec: Path(tmp).write_text(json.dumps(rec, indent=1)),
        )
        finished += 1
        st = rec["metrics"].get("status", "?")
        counts[st] = counts.get(st, 0) + 1
        el = time.perf_counter() - t0
        eta = el / finished * (len(todo) - finished)
        m = rec["metrics"]
        what = (
            f"rms {1e3 * m['rms_tracking_error_m']:.1f} mm, collisions {m['collisions']}"
            if isinstance(m.get("rms_tracking_error_m"), (int, float))
            else rec["error"][:70]
        )
        say(
            f"[{finished}/{len(todo)}] {rec['id']} {rec['setting']}: {st}, {what}  "
            f"({el:.0f} s, eta {eta:.0f} s)"
        )

    def crashed(r, exc):
        return {
            "id": r["id"],
            "draw": r["draw"],
            "setting": r["setting"],
            "params": r["params"],
            "metrics": {"status": "crashed"},
            "error": f"{type(exc).__name__}: {exc}",
        }

    from concurrent.futures.process import BrokenProcessPool

    pending = list(todo)
    try:
        while pending:
            if executor is None:
                executor, close = _executor(workers or max(os.cpu_count() or 1, 1), scheduler)
            futures = {executor.submit(run_one, spec.base, r, keep): r for r in pending}
            pending = []
            for fut in as_completed(futures):
                r = futures[fut]
                try:
                    rec = fut.result()
                except BrokenProcessPool as exc:  # a worker died: this run is retried
                    attempts[r["id"]] += 1
                    if own and attempts[r["id"]] < MAX_ATTEMPTS:
                        pending.append(r)
                    else:
                        record(crashed(r, exc), r)
                    continue
                except Exception as exc:  # the task itself could not run (a Dask worker lost)
                    record(crashed(r, exc), r)
                    continue
                record(rec, r)
            if pending:  # rebuild the pool the dead worker broke, and go on
                if close is not None:
                    _kill_workers(executor)
                executor, close = None, None
                say(f"a worker died: {len(pending)} runs go to a new pool")
    except BaseException:  # Ctrl-C, SIGTERM: stop the workers now; a rerun resumes
        if own and executor is not None:
            _kill_workers(executor)
            close = None
        raise
    finally:
        if close is not None:
            close()
    table = write_table(out, runs)
    wall = time.perf_counter() - t0
    return {
        "runs": len(runs),
        "ran": len(todo),
        "skipped": len(done),
        "wall_s": wall,
        "counts": counts,
        "table": str(table),
    }


def _read_table(out: Path) -> list[dict]:
    """The rows of ``OUT/results.csv``, checked: a CSV that ``mjnmpc sweep`` did not write (other
    columns, a draw that is no integer) is one line, not a traceback."""
    path = Path(out) / "results.csv"
    if not path.is_file():
        raise ConfigError("SWEEP_DIR", str(out), "a sweep output directory with results.csv")
    try:
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            rows = list(reader)
            cols = reader.fieldnames or []
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ConfigError("SWEEP_DIR", str(path), f"a readable results.csv ({exc})") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in cols]
    if missing:
        raise ConfigError(
            "SWEEP_DIR",
            str(path),
            f"a results.csv written by mjnmpc sweep (no column {missing[0]!r})",
        )
    for i, r in enumerate(rows):
        d = r.get("draw")
        if not isinstance(d, str) or not d.strip().isdigit() or None in r:
            raise ConfigError(
                "SWEEP_DIR",
                str(path),
                f"a results.csv written by mjnmpc sweep "
                f"(row {i + 2}: draw {d!r} is not an integer)",
            )
    return rows


def _f(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def summarize(out: str | Path, baseline: str | None = None) -> tuple[str, dict]:
    """The paired comparison of a sweep's settings: a text table and its numbers."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (e.g. never away)
        return _summarize(out, baseline)


def _summarize(out, baseline):
    rows = _read_table(Path(out))
    settings = list(dict.fromkeys(r["setting"] for r in rows))
    by = {s: {int(r["draw"]): r for r in rows if r["setting"] == s} for s in settings}
    valid = [
        d
        for d in sorted({int(r["draw"]) for r in rows})
        if all(d in by[s] and by[s][d]["status"] in ("completed", "failed") for s in settings)
    ]
    stats = {}
    lines = [
        f"{len(rows)} runs, {len(valid)} draws valid for every setting "
        f"({len({int(r['draw']) for r in rows}) - len(valid)} invalid: e.g. the start penetrates "
        "the obstacle)",
        "",
        f"{'setting':<14} {'RMS median':>10} {'IQR':>15} {'RMS away':>9} {'collide':>8} "
        f"{'clear med':>9} {'clear min':>9} {'at t':>6}   [mm, s; collide = runs with any contact; "
        "at t: when the worst run's minimum occurs]",
    ]
    for s in settings:
        rms = np.array([_f(by[s][d]["rms_tracking_error_m"]) for d in valid]) * 1e3
        away = np.array([_f(by[s][d]["rms_tracking_error_away_m"]) for d in valid]) * 1e3
        col = np.array([_f(by[s][d]["collisions"]) for d in valid])
        clr = np.array([_f(by[s][d]["min_clearance_m"]) for d in valid]) * 1e3
        clr_t = np.array([_f(by[s][d].get("min_clearance_time_s")) for d in valid])
        worst = int(np.nanargmin(clr)) if np.isfinite(clr).any() else None
        q1, q3 = np.nanpercentile(rms, [25, 75]) if len(rms) else (math.nan, math.nan)
        stats[s] = {
            "rms_median_mm": float(np.nanmedian(rms)) if len(rms) else math.nan,
            "rms_iqr_mm": [float(q1), float(q3)],
            "rms_away_median_mm": float(np.nanmedian(away)) if len(away) else math.nan,
            "runs_with_collision": int(np.sum(col > 0)),
            "clearance_median_mm": float(np.nanmedian(clr)) if len(clr) else math.nan,
            "clearance_min_mm": float(np.nanmin(clr)) if len(clr) else math.nan,
            "clearance_min_time_s": float(clr_t[worst]) if worst is not None else math.nan,
            "clearance_time_median_s": float(np.nanmedian(clr_t))
            if np.isfinite(clr_t).any()
            else math.nan,
            "n": len(valid),
        }
        st = stats[s]
        lines.append(
            f"{s:<14} {st['rms_median_mm']:>10.1f} {f'[{q1:.1f}, {q3:.1f}]':>15} "
            f"{st['rms_away_median_mm']:>9.1f} {st['runs_with_collision']:>4d}/{len(valid):<3d} "
            f"{st['clearance_median_mm']:>9.1f} {st['clearance_min_mm']:>9.1f} "
            f"{st['clearance_min_time_s']:>6.1f}"
        )
    if baseline is not None and baseline not in settings:
        raise unknown_key("--baseline", baseline, settings)
    base = baseline or next((s for s in settings if "fuzzy" in s.lower()), settings[0])
    lines.append("")
    for s in settings:
        if s == base:
            continue
        a = np.array([_f(by[base][d]["rms_tracking_error_m"]) for d in valid])
        b = np.array([_f(by[s][d]["rms_tracking_error_m"]) for d in valid])
        ca = np.array([_f(by[base][d]["collisions"]) > 0 for d in valid], dtype=bool)
        cb = np.array([_f(by[s][d]["collisions"]) > 0 for d in valid], dtype=bool)
        better = float(np.mean(a < b)) if len(a) else math.nan
        both_clear = ~ca & ~cb
        better_clear = (
            float(np.mean(a[both_clear] < b[both_clear])) if both_clear.any() else math.nan
        )
        stats[f"{base} vs {s}"] = {
            "share_lower_rms": better,
            "share_lower_rms_both_collision_free": better_clear,
            "median_rms_difference_mm": float(np.nanmedian(a - b) * 1e3) if len(a) else math.nan,
        }
        lines.append(
            f"paired, {base} vs {s}: lower RMS in {100 * better:.0f} % of draws "
            f"({100 * better_clear:.0f} % of those where neither collides), "
            f"median difference {stats[f'{base} vs {s}']['median_rms_difference_mm']:+.1f} mm"
        )
    return "\n".join(lines), stats


def plot_summary(out: str | Path) -> Path:
    """``OUT/summary.png``: RMS error and minimum clearance per setting over the valid draws."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _read_table(Path(out))
    settings = list(dict.fromkeys(r["setting"] for r in rows))
    ok = [r for r in rows if r["status"] in ("completed", "failed")]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))

    def finite(values):  # a box of no values (an all-invalid setting) is drawn empty
        v = np.array(values, dtype=float)
        return v[np.isfinite(v)]

    data = [
        finite([_f(r["rms_tracking_error_m"]) * 1e3 for r in ok if r["setting"] == s])
        for s in settings
    ]
    ax[0].boxplot(data)
    ax[0].set_xticks(range(1, len(settings) + 1), settings)
    ax[0].set_ylabel("RMS tracking error [mm]")
    if any(len(d) and np.all(d > 0) for d in data):  # a log scale needs positive values
        ax[0].set_yscale("log")
    clr = [
        finite([_f(r["min_clearance_m"]) * 1e3 for r in ok if r["setting"] == s]) for s in settings
    ]
    ax[1].boxplot(clr)
    ax[1].set_xticks(range(1, len(settings) + 1), settings)
    ax[1].axhline(0, color="r", lw=0.8)
    ax[1].set_ylabel("minimum clearance [mm] (< 0: contact)")
    try:
        name = json.loads((Path(out) / "sweep.json").read_text())["name"]
    except (OSError, ValueError, KeyError):
        name = Path(out).name
    fig.suptitle(f"{name}: {len(ok)} runs that started collision-free")
    fig.tight_layout()
    path = Path(out) / "summary.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main_progress(stream=sys.stderr):
    def say(msg):
        stream.write(msg + "\n")
        stream.flush()

    return say
