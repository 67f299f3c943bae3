"""Run outputs: ``log.npz``, ``metrics.json`` and ``plant.mjb.gz``, written atomically, and the checks
that an output location can take them, made before anything runs.

The promise (README): nothing written is lost, and an output problem is one line. So before a
run simulates, its output directory is checked -- a directory (not below a regular file), empty
or ``--overwrite``, writable (a probe file is created and removed: permissions, a read-only
filesystem, a full disk all show there, where ``os.access`` misses the last two), with room for
the estimated log. While writing, each file goes to a temp file renamed over the target
(`mjnmpc.files.atomic_write`), ``metrics.json`` last: a directory with ``metrics.json`` holds the
whole run. A write that fails (ENOSPC) keeps the files already complete and says which, in one
`OutputError` line; Ctrl-C and SIGTERM are held back until the files being written are complete
(`mjnmpc.signals.deferred`). Into a folder with an earlier run, the new run is written aside and
swapped in, so the folder never mixes two runs.
"""

from __future__ import annotations

import gzip
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mjnmpc import signals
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


def _existing(d: Path, field: str) -> Path:
    """The first existing folder of ``d`` and its parents; `OutputError` if it is a file."""
    for parent in [d, *d.parents]:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(field, str(d), f"a directory path ({parent} is a file)")
            return parent
    return Path(".")  # pragma: no cover - a relative path's root is the working directory


def check_writable(directory: str | Path, field: str, *, create: bool = True) -> Path:
    """A file can be written in ``directory``: a probe file is created, written, flushed and
    removed, in ``directory`` or, with ``create=False`` and ``directory`` not there yet, in its
    first existing parent (nothing is left behind: bad input must not leave folders).
    ``OutputError`` naming ``field`` otherwise (below a regular file, no permission, a
    read-only filesystem, a full disk, a name too long).

    Args:
        directory: The folder.
        field: The option or argument named in the error.
        create: Create ``directory`` (and its parents) if it is not there.
    """
    d = Path(directory)
    try:
        where = _existing(d, field)
        if create:
            d.mkdir(parents=True, exist_ok=True)
            where = d
        fd, probe = tempfile.mkstemp(dir=where, prefix=".mjnmpc-probe-")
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


def _sizes(need: int, free: int) -> tuple[str, str]:
    """``need`` and ``free`` [bytes] in MB with as many digits as tell them apart."""
    for digits in range(4):
        a, b = f"{need / 1e6:.{digits}f}", f"{free / 1e6:.{digits}f}"
        if a != b:
            break
    return f"{a} MB", f"{b} MB"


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
    out: str | Path,
    overwrite: bool,
    *,
    need_bytes: int = 0,
    field: str = "--out",
    hint: str = "pass --overwrite",
) -> Path:
    """Check, before a run simulates, that ``out`` can take its files: a directory (new, empty, or
    ``overwrite``), writable, with ``need_bytes`` (times a margin) free. Creates nothing: the
    folder is made when the files are written.

    Args:
        out: The run's folder.
        overwrite: A folder that already holds files is allowed (its run files are replaced).
        need_bytes: The estimated size of the log [bytes] (`estimate_log_bytes`).
        field: The option or argument named in an error.
        hint: How the caller allows a non-empty folder, for the error.
    """
    out = Path(out)
    try:
        if out.exists() and not out.is_dir():
            raise ConfigError(field, str(out), "a directory path (a file of that name exists)")
        if out.is_dir() and any(out.iterdir()) and not overwrite:
            raise ConfigError(field, str(out), f"a new or empty directory, or {hint}")
    except ValueError as exc:  # a NUL in the path
        if isinstance(exc, ConfigError):
            raise
        raise OutputError(field, str(out), f"a valid path ({exc})") from None
    except OSError as exc:  # a name too long, no permission to look
        raise OutputError(field, str(out), f"a readable directory ({_reason(exc)})") from None
    check_writable(out, field, create=False)
    if need_bytes:
        free = shutil.disk_usage(_existing(out, field)).free
        need = int(need_bytes * SPACE_MARGIN) + HEADROOM
        if free < need:
            need_mb, free_mb = _sizes(need, free)
            raise OutputError(
                field,
                str(out),
                f"a location with about {need_mb} free for the run's log (it has {free_mb})",
            )
    return out


def _json_safe(value):
    """``value`` with every non-finite float replaced by None (JSON's null)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _jobs(result: RunResult) -> list[tuple[str, Callable[[str], None] | None]]:
    """The run's files in the order written (`RUN_FILES`: metrics last), each a writer of a
    temp path (None: the run has no such file)."""

    def npz(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **result.log)

    def js(tmp: str) -> None:  # strictly valid JSON: an undefined figure (NaN) is null
        with open(tmp, "w") as fh:
            json.dump(_json_safe(result.metrics), fh, indent=2, allow_nan=False)
            fh.write("\n")

    def mjb(tmp: str) -> None:
        Path(tmp).write_bytes(gzip.compress(result.plant_mjb or b"", 6, mtime=0))

    return [
        ("log.npz", npz),
        ("plant.mjb.gz", mjb if result.plant_mjb is not None else None),
        ("metrics.json", js),
    ]


def _write(jobs: list, folder: Path, out: Path, kept: str) -> list[str]:
    """Write ``jobs`` into ``folder``, each atomically; a failed write is one `OutputError`
    saying what ``kept`` (the files complete so far, or the earlier run)."""
    done: list[str] = []
    for name, write in jobs:
        if write is None:
            continue
        try:
            atomic_write(folder / name, write)
        except OSError as exc:  # ENOSPC, EDQUOT, EIO: the temp file is already removed
            what = kept or f"written completely and kept: {', '.join(done) or 'nothing'}"
            raise OutputError(
                "--out",
                str(out),
                f"a location that takes the run's files "
                f"(writing {name} failed: {_reason(exc)}; {what})",
            ) from None
        done.append(name)
    return done


def _swap(jobs: list, out: Path) -> None:
    """Replace an earlier run in ``out`` by this one: the new files are written aside (a
    hidden folder in ``out``), then moved in by renames, the earlier ``metrics.json`` removed
    first and the new one moved in last, so ``out`` never shows one run's metrics beside
    another's log. A failed write leaves the earlier run whole."""
    aside = Path(tempfile.mkdtemp(dir=out, prefix=".mjnmpc-new-"))
    try:
        kept = "the earlier run in the folder is kept whole; nothing of this run was written"
        done = _write(jobs, aside, out, kept)
        (out / "metrics.json").unlink(missing_ok=True)
        for name in RUN_FILES:
            if name in done:
                os.replace(aside / name, out / name)
            elif name != "metrics.json":  # the earlier run's, of no use beside this log
                (out / name).unlink(missing_ok=True)
    finally:
        shutil.rmtree(aside, ignore_errors=True)


def write_outputs(result: RunResult, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``log.npz``, ``plant.mjb.gz`` (the compiled plant, for replays) and, last,
    ``metrics.json``, each atomically (temp file + rename), with Ctrl-C and SIGTERM held until
    they are done: a folder with ``metrics.json`` holds one whole run. Into a folder that holds
    an earlier run, the new files are written aside first and then swapped in (`_swap`). A
    failed write (a full disk) removes its temp file, keeps the files already complete (or the
    earlier run) and raises one `OutputError` line that says which."""
    out = Path(out_dir)
    jobs = _jobs(result)
    with signals.deferred():  # Ctrl-C and SIGTERM wait until the files are complete
        if any((out / name).exists() for name in RUN_FILES):
            _swap(jobs, out)
        else:
            _write(jobs, out, out, "")
    return out / "log.npz", out / "metrics.json"


def remove_stale(out: str | Path, written: Iterable[str | Path]) -> list[Path]:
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
