"""Running a sweep: the missing runs of a spec on a process pool or a Dask cluster, each
recorded atomically in ``OUT/runs/``, then ``OUT/results.csv``."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import sys
import time
from collections.abc import Callable
from concurrent.futures import as_completed
from pathlib import Path
from typing import Any, TextIO

from mjnmpc.errors import ConfigError, MjnmpcError
from mjnmpc.files import atomic_write
from mjnmpc.studies.sweep.pool import SweepLock, kill_workers, make_executor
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


def run_one(base: str, run: dict, keep_log: bool = False) -> dict:
    """One run (in a worker): its parameters and metrics, or the error that stopped it, and
    the scenario's warnings (one line each). With ``keep_log`` the record also carries the
    `mjnmpc.sim.loop.RunResult` (key ``"result"``) for the caller to write."""
    import io
    import warnings
    from contextlib import redirect_stdout

    from mjnmpc.scenario.load import load_scenario
    from mjnmpc.sim.loop import simulate

    out = {k: run[k] for k in ("id", "draw", "grid", "setting", "params") if k in run}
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
    row = {
        "id": rec["id"],
        "draw": rec["draw"],
        "grid": rec.get("grid", ""),
        "setting": rec["setting"],
    }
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
    cols: list[str] = []
    for r in rows:
        cols.extend(c for c in r if c not in cols)

    def write(tmp: str) -> None:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=cols)
            w.writeheader()
            w.writerows(rows)

    return atomic_write(out / "results.csv", write)


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    executor: Any = None,
    progress: Callable[[str], None] | None = None,
    keep_logs: bool | None = None,
) -> dict:
    """Run the missing runs of ``spec`` into ``out``; returns a summary of this invocation.

    ``keep_logs`` (default: the spec's) also writes each run's ``log.npz``, ``metrics.json``
    and ``plant.mjb.gz`` to ``out/runs/RUN_ID/``, so that ``mjnmpc plot`` and ``mjnmpc render``
    work on it; runs an earlier invocation finished without their logs run again for them
    (they are deterministic: the same results), and the first progress line says so. A setting
    renamed since the earlier invocation (the same overrides) keeps its runs, relabelled, in
    one line."""
    if scheduler is not None and not str(scheduler).strip():
        raise ConfigError(
            "--scheduler",
            scheduler,
            "a Dask scheduler address such as tcp://host:8786 (leave --scheduler out to run "
            "on local processes)",
        )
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
    keep = spec.keep_logs if keep_logs is None else keep_logs
    with SweepLock(out):
        try:
            sweep = _Sweep(spec, out, runs, keep, progress or (lambda msg: None))
            return sweep.run(workers=workers, scheduler=scheduler, executor=executor)
        except OSError as exc:  # a full or failing disk: each record is atomic, a rerun resumes
            raise _output_error(exc, out) from None


def _output_error(exc: OSError, out: Path) -> Exception:
    """A full, read-only or failing disk as one line (the records so far are kept); any other
    OSError as it is."""
    import errno

    from mjnmpc.errors import OutputError

    if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EACCES):
        return exc
    return OutputError(
        "--out",
        str(out),
        f"a location that takes the sweep's files ({exc.strerror or type(exc).__name__}; the "
        "runs recorded so far are kept: rerun to resume)",
    )


class _Sweep:
    """One invocation of a sweep in its locked output directory: which runs are done (matched
    by id and key), running the rest, recording each as it finishes."""

    def __init__(
        self, spec: SweepSpec, out: Path, runs: list[dict], keep: bool, say: Callable[[str], None]
    ) -> None:
        self.spec, self.out, self.runs, self.keep, self.say = spec, out, runs, keep, say
        self.counts = {"completed": 0, "failed": 0, "invalid": 0, "crashed": 0, "interrupted": 0}
        self.reasons: dict[str, str] = {}  # an invalid run's reason -> the first run it stopped
        self.finished = 0
        self.todo: list[dict] = []
        self.t0 = time.perf_counter()

    def run(self, *, workers: int | None, scheduler: str | None, executor: Any) -> dict:
        """Plan, run what is missing, write ``results.csv``: this invocation's summary."""
        self._claim_directory()
        self._remove_stale_temporaries()
        done = self._plan()
        self.t0 = time.perf_counter()
        self._execute(workers, scheduler, executor)
        table = write_table(self.out, self.runs)
        return {
            "runs": len(self.runs),
            "ran": len(self.todo),
            "skipped": len(done),
            "wall_s": time.perf_counter() - self.t0,
            "counts": self.counts,
            "table": str(table),
        }

    def _remove_stale_temporaries(self) -> None:
        """Temporary files (`mjnmpc.files.atomic_write`'s ``.NAME.*.tmp``) that a sweep killed
        while writing left behind (SIGKILL cannot be caught): under the lock no other sweep
        writes here, so every one is stale. They were never results."""
        for folder in (self.out, self.out / "runs"):
            for tmp in folder.glob(".*.tmp"):
                with contextlib.suppress(OSError):
                    tmp.unlink()

    def _claim_directory(self) -> None:
        """The manifest names the sweep: another sweep's directory is refused; this sweep's runs
        are matched by their keys, so an edited spec (draws, seed, set, grid) reruns what
        changed."""
        spec, out = self.spec, self.out
        mpath = out / "sweep.json"
        if mpath.is_file():
            try:
                old = json.loads(mpath.read_text())
            except (OSError, ValueError):
                old = {}
            if not isinstance(old, dict) or old.get("name") != spec.name:
                name = old.get("name") if isinstance(old, dict) else None
                raise ConfigError(
                    "--out",
                    str(out),
                    f"a new directory or one of this same sweep ({name!r} is there)",
                )
        manifest = {"name": spec.name, "base": spec.base, "runs": len(self.runs), "seed": spec.seed}
        text = json.dumps(manifest, indent=2)

        def write(tmp: str) -> None:
            Path(tmp).write_text(text)

        atomic_write(mpath, write)

    def _plan(self) -> set[str]:
        """The ids done already (their records kept, relabelled if their setting was renamed);
        ``todo`` the rest. With kept logs, a done run without its log is run again."""
        recs = _records(self.out)
        done: set[str] = set()
        relabel: dict[tuple, list[dict]] = {}
        unlogged = 0
        for r in self.runs:
            rec = recs.get(r["id"])
            if rec is None or rec.get("key") != r["key"]:
                continue
            if rec.get("metrics", {}).get("status") in RETRY_STATUSES:
                continue
            if self.keep and not self._has_log(rec):
                unlogged += 1
                continue
            if rec.get("setting") != r["setting"]:
                relabel.setdefault((rec.get("setting"), r["setting"]), []).append(rec)
            done.add(r["id"])
        for (old, new), recs_ in relabel.items():
            for rec in recs_:
                rec["setting"] = new
                self._write_record(rec)
            self.say(f"setting {old!r} is now {new!r} (the same overrides): {len(recs_)} runs kept")
        self.todo = [r for r in self.runs if r["id"] not in done]
        logs = f"; {unlogged} done before without logs run again to keep them" if unlogged else ""
        self.say(
            f"{self.spec.name}: {len(self.runs)} runs, {len(done)} already done, "
            f"{len(self.todo)} to run{logs}"
        )
        return done

    def _has_log(self, rec: dict) -> bool:
        d = rec.get("log_dir")
        return isinstance(d, str) and (self.out / d / "metrics.json").is_file()

    def _write_record(self, rec: dict) -> None:
        text = json.dumps(rec, indent=1)

        def write(tmp: str) -> None:
            Path(tmp).write_text(text)

        atomic_write(self.out / "runs" / f"{rec['id']}.json", write)

    def record(self, rec: dict, r: dict) -> None:
        """Keep a finished run: its log (with keep_logs, written here, not in the worker: a Dask
        worker's disk may not be ours), its record, a progress line."""
        rec["key"] = r["key"]
        rec.setdefault("grid", r.get("grid"))
        result = rec.pop("result", None)
        if result is not None:
            from mjnmpc.runlog.write import write_outputs

            run_dir = self.out / "runs" / rec["id"]
            run_dir.mkdir(parents=True, exist_ok=True)
            write_outputs(result, run_dir)
            rec["log_dir"] = str(run_dir.relative_to(self.out))
        self._write_record(rec)
        self.finished += 1
        st = rec["metrics"].get("status", "?")
        self.counts[st] = self.counts.get(st, 0) + 1
        self.say(self._progress_line(rec, st))

    def _progress_line(self, rec: dict, status: str) -> str:
        """``[k/n] ID SETTING: STATUS, WHAT (elapsed, eta)``; an invalid or crashed run's
        reason whole, the first time it occurs (later ones name that run)."""
        el = time.perf_counter() - self.t0
        eta = el / self.finished * (len(self.todo) - self.finished)
        m = rec["metrics"]
        if isinstance(m.get("rms_tracking_error_m"), (int, float)):
            what = f"rms {1e3 * m['rms_tracking_error_m']:.1f} mm, collisions {m['collisions']}"
        elif rec.get("error", "") in self.reasons:
            what = f"the same reason as {self.reasons[rec['error']]}"
        else:
            self.reasons[rec.get("error", "")] = rec["id"]
            what = rec.get("error", "")
        return (
            f"[{self.finished}/{len(self.todo)}] {rec['id']} {rec['setting']}: {status}, {what}"
            f"  ({el:.0f} s, eta {eta:.0f} s)"
        )

    def _execute(self, workers: int | None, scheduler: str | None, executor: Any) -> None:
        """Run ``todo`` on ``executor`` (default: a pool of our own, rebuilt when a worker dies:
        its run is tried again, at most `MAX_ATTEMPTS` times in all)."""
        own, close = executor is None, None
        attempts = {r["id"]: 0 for r in self.todo}
        pending = list(self.todo)
        try:
            while pending:
                if executor is None:
                    n = workers or max(os.cpu_count() or 1, 1)
                    executor, close = make_executor(n, scheduler)
                pending = self._submit(executor, pending, attempts, own)
                if pending:  # rebuild the pool the dead worker broke, and go on
                    if close is not None:
                        kill_workers(executor)
                    executor, close = None, None
                    self.say(f"a worker died: {len(pending)} runs go to a new pool")
        except BaseException:  # Ctrl-C, SIGTERM: stop the workers now; a rerun resumes
            if own and executor is not None:
                kill_workers(executor)
                close = None
            raise
        finally:
            if close is not None:
                close()

    def _submit(self, executor: Any, runs: list[dict], attempts: dict, own: bool) -> list[dict]:
        """Submit ``runs`` and record each as it finishes; the runs to try again (their worker
        died) are returned."""
        from concurrent.futures.process import BrokenProcessPool

        futures = {executor.submit(run_one, self.spec.base, r, self.keep): r for r in runs}
        again = []
        for fut in as_completed(futures):
            r = futures[fut]
            try:
                rec = fut.result()
            except BrokenProcessPool as exc:  # a worker died: this run is retried
                attempts[r["id"]] += 1
                if own and attempts[r["id"]] < MAX_ATTEMPTS:
                    again.append(r)
                else:
                    self.record(_crashed(r, exc), r)
                continue
            except Exception as exc:  # the task itself could not run (a Dask worker lost)
                self.record(_crashed(r, exc), r)
                continue
            self.record(rec, r)
        return again


def _crashed(r: dict, exc: BaseException) -> dict:
    """The record of a run whose worker died or whose task could not run."""
    rec = {k: r[k] for k in ("id", "draw", "grid", "setting", "params") if k in r}
    return {**rec, "metrics": {"status": "crashed"}, "error": f"{type(exc).__name__}: {exc}"}


def main_progress(stream: TextIO = sys.stderr) -> Callable[[str], None]:
    """A progress callback that writes each line to ``stream`` at once."""

    def say(msg: str) -> None:
        stream.write(msg + "\n")
        stream.flush()

    return say
