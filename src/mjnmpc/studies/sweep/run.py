"""Running a sweep: the missing runs of a spec on a process pool or a Dask cluster, each
recorded atomically in ``OUT/runs/``, then ``OUT/results.csv``."""

from __future__ import annotations

import csv
import json
import os
import sys
import threading
import time
from concurrent.futures import as_completed
from pathlib import Path

from mjnmpc.errors import ConfigError, MjnmpcError
from mjnmpc.files import atomic_write
from mjnmpc.studies.sweep.spec import SweepSpec, check_sweep, expand, run_key, scenario_source

__all__ = ["TIMING_COLUMNS", "main_progress", "run_one", "run_sweep", "write_table"]


# A run with one of these statuses did not finish for reasons of its own (a worker killed, the
# sweep interrupted): a resumed sweep runs it again. Every other status is a result.
RETRY_STATUSES = ("crashed", "interrupted")


# A run whose worker died (a BrokenProcessPool) is tried this many times in all, on a rebuilt
# pool; a run that kills its worker every time is then recorded as crashed.
MAX_ATTEMPTS = 3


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

    from mjnmpc.scenario.load import load_scenario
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
        data, path = scenario_source(spec.base)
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


def main_progress(stream=sys.stderr):
    def say(msg):
        stream.write(msg + "\n")
        stream.flush()

    return say
