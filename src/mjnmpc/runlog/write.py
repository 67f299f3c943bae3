"""Run outputs: ``log.npz``, ``metrics.json`` and ``plant.mjb.gz``, written atomically, and the checks
that an output location can take them, made before anything runs.

The promise (README): nothing written is lost, and an output problem is one line. So before a
run simulates, its output directory is checked -- a directory (not below a regular file), empty
or ``--overwrite``, writable (a probe file is created and removed: permissions, a read-only
filesystem, a full disk all show there, where ``os.access`` misses the last two), with room for
the estimated log. While writing, each file goes to a temp file renamed over the target
(`mjnmpc.files.atomic_write`), ``metrics.json`` last: a directory with ``metrics.json`` holds the
whole run. A write that fails (ENOSPC) keeps the files already complete and says which, in one
`OutputError` line; Ctrl-C and SIGTERM are held back until the files being written are complete.
"""

from __future__ import annotations

import gzip
import json
import os
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjnmpc.errors import ConfigError, OutputError
from mjnmpc.files import atomic_write

if TYPE_CHECKING:  # sim imports this module: the type only, no cycle at run time
    from mjnmpc.scenario.model import Scenario
    from mjnmpc.sim.loop import RunResult

__all__ = [
    "write_outputs",
    "prepare_out_dir",
    "check_writable",
    "estimate_log_bytes",
    "remove_stale",
    "RUN_FILES",
    "FIGURES",
]

RUN_FILES = ("log.npz", "plant.mjb.gz", "metrics.json")  # in the order written: metrics last
FIGURES = (
    "path.png",
    "tracking_error.png",
    "joint_positions.png",
    "joint_velocities.png",
    "voltages.png",
    "postures.png",
    "weights.png",
    "clearance_solve_time.png",
)
VIDEO = "video.mp4"
FINE_PERIOD = 0.01  # [s] the fine log's resolution (mjnmpc.sim.loop.FINE_PERIOD; not imported: sim
#                     imports this module)
SPACE_MARGIN = 1.5  # free space asked for: the estimate times this, plus HEADROOM
HEADROOM = 8 << 20  # [bytes] the plant (a mesh scene is a few MB) and the temp file's rename


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def check_writable(directory: str | Path, field: str) -> Path:
    """``directory`` exists or is created, and a file can be written in it: a probe file is
    created, written, flushed and removed. ``OutputError`` naming ``field`` otherwise (below a
    regular file, no permission, a read-only filesystem, a full disk)."""
    d = Path(directory)
    try:
        for parent in [d, *d.parents]:  # the first existing ancestor must be a directory
            if parent.exists():
                if not parent.is_dir():
                    raise OutputError(field, str(d), f"a directory path ({parent} is a file)")
                break
        d.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=d, prefix=".mjnmpc-probe-")
        try:
            os.write(fd, b"\0" * 4096)
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    except OutputError:
        raise
    except ValueError as exc:  # a NUL in the path
        raise OutputError(field, str(d), f"a valid path ({exc})") from None
    except OSError as exc:
        raise OutputError(field, str(d), f"a writable directory ({_reason(exc)})") from None
    return d


def estimate_log_bytes(scenario: Scenario) -> int:
    """An upper estimate of ``log.npz``'s size [bytes] for ``scenario`` (np.savez: float64)."""
    nq = int(scenario.robot.nq) if scenario.robot is not None else 4
    samples = int(scenario.duration / scenario.period) + 2
    fine = int(scenario.duration / FINE_PERIOD) + 2
    np_ = int(scenario.nmpc_config.Np if scenario.nmpc_config is not None else 1)
    per_sample = 10 + 4 * nq + 2 * np_ + 6 * (nq + 2)  # t, q, qd, V, ee, ref, ..., Q, R, capsules
    per_fine = 8 + nq  # t, q, ee, ref, clearance
    return 8 * (samples * per_sample + fine * per_fine)


def prepare_out_dir(
    out: str | Path, overwrite: bool, *, need_bytes: int = 0, field: str = "--out"
) -> Path:
    """Check, before a run simulates, that ``out`` can take its files: a directory (new, empty, or
    ``overwrite``), writable, with ``need_bytes`` (times a margin) free."""
    out = Path(out)
    try:
        if out.exists() and not out.is_dir():
            raise ConfigError(field, str(out), "a directory path (a file of that name exists)")
        if out.is_dir() and any(out.iterdir()) and not overwrite:
            raise ConfigError(field, str(out), "a new or empty directory, or pass --overwrite")
    except ValueError as exc:  # a NUL in the path
        raise OutputError(field, str(out), f"a valid path ({exc})") from None
    except OSError as exc:
        raise OutputError(field, str(out), f"a readable directory ({_reason(exc)})") from None
    check_writable(out, field)
    if need_bytes:
        free = shutil.disk_usage(out).free
        need = int(need_bytes * SPACE_MARGIN) + HEADROOM
        if free < need:
            raise OutputError(
                field,
                str(out),
                f"a location with about {need / 1e6:.0f} MB free "
                f"for the run's log (it has {free / 1e6:.0f} MB)",
            )
    return out


@contextmanager
def _signals_held():
    """Ctrl-C and SIGTERM wait until the block is done (then act as usual): the files being
    written are completed first. Only in the main thread, where Python handles signals."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, lambda s, f: got.append(s))
        except (ValueError, OSError):  # pragma: no cover - an embedding that owns the signals
            pass
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if got:
            os.kill(os.getpid(), got[0])  # delivered now, to the handlers the caller had


def _json_safe(value):
    """``value`` with every non-finite float replaced by None (JSON's null)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def write_outputs(result: RunResult, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``log.npz``, ``plant.mjb.gz`` (the compiled plant, for replays) and, last,
    ``metrics.json``, each atomically (temp file + rename), with Ctrl-C and SIGTERM held until
    they are done. A failed write (a full disk) removes its temp file, keeps the files already
    complete and raises one `OutputError` line that names them."""
    out = Path(out_dir)

    def npz(tmp):
        with open(tmp, "wb") as fh:
            np.savez(fh, **result.log)

    def js(tmp):  # strictly valid JSON: an undefined figure (NaN) is null
        with open(tmp, "w") as fh:
            json.dump(_json_safe(result.metrics), fh, indent=2, allow_nan=False)
            fh.write("\n")

    def mjb(tmp):
        Path(tmp).write_bytes(gzip.compress(result.plant_mjb, 6, mtime=0))

    jobs = [
        ("log.npz", npz),
        ("plant.mjb.gz", mjb if result.plant_mjb is not None else None),
        ("metrics.json", js),
    ]
    done: list[str] = []
    with _signals_held():
        for name, write in jobs:
            if write is None:
                continue
            try:
                atomic_write(out / name, write)
            except OSError as exc:  # ENOSPC, EDQUOT, EIO: the temp file is already removed
                raise OutputError(
                    "--out",
                    str(out),
                    f"a location that takes the run's files "
                    f"(writing {name} failed: {_reason(exc)}; written completely and kept: "
                    f"{', '.join(done) or 'nothing'})",
                ) from None
            done.append(name)
    return out / "log.npz", out / "metrics.json"


def remove_stale(out: str | Path, written) -> list[Path]:
    """After ``--overwrite``: remove the run files of an earlier run in ``out`` (its log,
    metrics, plant, figures, video) that this run did not write, so that no figure of another
    run sits beside the new log. Files that mjnmpc does not write are left alone."""
    out = Path(out)
    keep = {Path(p).resolve() for p in written}
    removed = []
    for name in (*RUN_FILES, *FIGURES, VIDEO):
        p = out / name
        if p.is_file() and p.resolve() not in keep:
            p.unlink()
            removed.append(p)
    return removed
