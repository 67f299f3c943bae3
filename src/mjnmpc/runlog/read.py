"""Reading a run back: ``log.npz`` checked before anything works on it (`load_log`), and the
plant's compiled model saved with the run (`plant_model`), for the figures and replays."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mjnmpc.errors import ConfigError

if TYPE_CHECKING:
    from mjnmpc._mujoco import mujoco

__all__ = ["load_log", "plant_model", "MAX_LOG_ROWS", "MAX_LOG_TIME", "MAX_ARRAY_BYTES"]


# Bounds of a log that `load_log` accepts, with their reasons: the longest run the schema allows
# (MAX_DURATION = 3600 s) logs 360 000 fine rows (10 ms) and, at the shortest period, as many
# samples; a log past these was not written by a run (or was damaged) and would make plot and
# render allocate without bound or hang (a t_fine of 1e12 s is 3e13 video frames).
MAX_LOG_ROWS = 1_000_000


MAX_LOG_TIME = 4000.0  # [s] MAX_DURATION with room for the last hold


MAX_ARRAY_BYTES = 1 << 30  # [bytes] any one array of log.npz, read from its header before loading


_PER_SAMPLE = ("t", "q", "qd", "voltages")  # required, one row per control sample


_PER_FINE = ("t_fine", "ee_fine", "ref_fine")  # required, one row per 10 ms


def _headers(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype[Any]]]:
    """``{name: (shape, dtype)}`` of every array in an .npz, from the headers only: a huge or
    pickled array is refused before it is read."""
    import zipfile

    heads = {}
    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with z.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                read = (
                    np.lib.format.read_array_header_1_0
                    if version == (1, 0)
                    else np.lib.format.read_array_header_2_0
                )
                shape, _, dtype = read(fh)
            heads[info.filename[:-4]] = (shape, dtype)
    return heads


# The arrays `_check_log` checks when present: (name, the times it has one row per, its width:
# None for one value per row, a number of columns, or "nq" for one per joint of 'q', and whether a
# run writes it finite)
_ARRAYS = (
    ("q", "t", "nq", True),
    ("qd", "t", "nq", True),
    ("voltages", "t", "nq", False),
    ("ee", "t", 3, False),
    ("ref", "t", 3, False),
    ("clearance", "t", None, False),
    ("solve_time", "t", None, False),
    ("ee_fine", "t_fine", 3, True),
    ("ref_fine", "t_fine", 3, True),
    ("q_fine", "t_fine", "nq", True),
    ("clearance_fine", "t_fine", None, False),
)


def _times_problem(name: str, v: np.ndarray) -> str | None:
    """What is wrong with the times ``v`` [s] of array ``name`` (None: nothing)."""
    if v.ndim != 1:
        return f"'{name}' has shape {v.shape}, not one row per time"
    if len(v) > MAX_LOG_ROWS:
        return f"'{name}' has {len(v)} rows, more than {MAX_LOG_ROWS}"
    if not np.all(np.isfinite(v)) or (len(v) and (v[0] < 0 or v[-1] > MAX_LOG_TIME)):
        return f"'{name}' holds times outside [0, {MAX_LOG_TIME:g}] s"
    if len(v) > 1 and not np.all(np.diff(v) > 0):
        return f"'{name}' does not increase"
    return None


def _array_problem(log: Mapping[str, np.ndarray], name: str, rows: str, width, finite: bool):
    """What is wrong with ``log[name]`` against its row of `_ARRAYS` (None: nothing)."""
    v, n, nq = log[name], len(log[rows]), log["q"].shape[1]
    want = (n,) if width is None else (n, nq if width == "nq" else width)
    if v.shape != want:
        per = f"one row per '{rows}'" + (", one column per joint of 'q'" if width == "nq" else "")
        return f"'{name}' has shape {v.shape}, not {want} ({per})"
    if finite and not np.all(np.isfinite(v)):
        return f"'{name}' holds NaN or inf"
    return None


def _log_problem(log: Mapping[str, np.ndarray]) -> str | None:
    """The first disagreement among a run log's arrays (None: they agree): numeric, finite where
    a run writes finite values, the per-sample arrays with one row per ``t``, the fine arrays with
    one per ``t_fine``, times increasing (`_ARRAYS`)."""
    for k, v in log.items():
        if v.dtype.kind not in "biufU" and v.dtype != np.bool_:
            return f"'{k}' has dtype {v.dtype}"
    for k in ("t", "t_fine", *(row[0] for row in _ARRAYS)):
        if k in log and log[k].dtype.kind not in "biuf":
            return f"'{k}' is not numeric"
    for k in ("t", "t_fine"):
        if (why := _times_problem(k, log[k])) is not None:
            return why
    if log["q"].ndim != 2 or log["q"].shape[1] < 1:
        return f"'q' has shape {log['q'].shape}, not (samples, joints)"
    for name, rows, width, finite in _ARRAYS:
        if name in log and (why := _array_problem(log, name, rows, width, finite)) is not None:
            return why
    caps, n = log.get("capsules"), len(log["t"])
    if caps is not None and (caps.ndim != 4 or caps.shape[0] != n or caps.shape[2:] != (2, 3)):
        return f"'capsules' has shape {caps.shape}, not ({n}, K, 2, 3)"
    return None


def _check_log(log: Mapping[str, np.ndarray], where: str) -> None:
    """`ConfigError` naming the first problem of `_log_problem`, if any."""
    why = _log_problem(log)
    if why is not None:
        raise ConfigError("LOG_DIR", where, f"a run log as mjnmpc run writes it ({why})")


def load_log(log_dir: str | Path) -> dict[str, np.ndarray]:
    """Read ``LOG_DIR/log.npz`` and check it (`_check_log`): a missing, damaged or foreign log is
    one `ConfigError` line, before plot or render work on it."""
    path = Path(log_dir) / "log.npz"
    if not path.is_file():
        raise ConfigError("LOG_DIR", str(log_dir), "a run directory containing log.npz")
    try:
        for k, (shape, dtype) in _headers(path).items():
            if dtype.hasobject:
                raise ConfigError(
                    "LOG_DIR", str(path), f"a run log without Python objects ('{k}' holds them)"
                )
            if int(np.prod(shape, dtype=np.float64)) * dtype.itemsize > MAX_ARRAY_BYTES:
                raise ConfigError(
                    "LOG_DIR",
                    str(path),
                    f"a run log ('{k}' has shape {shape}, more than {MAX_ARRAY_BYTES >> 20} MB)",
                )
        with np.load(path, allow_pickle=False) as f:
            log = {k: f[k] for k in f.files}
    except ConfigError:
        raise
    except Exception as exc:
        raise ConfigError(
            "LOG_DIR", str(path), f"a readable log.npz ({type(exc).__name__}: {exc})"
        ) from None
    for k in (*_PER_SAMPLE, *_PER_FINE):
        if k not in log:
            raise ConfigError("LOG_DIR", str(path), f"a run log with '{k}'")
    _check_log(log, str(path))
    return log


def _saved_plant(mjb: Path) -> mujoco.MjModel | None:
    """The model in ``plant.mjb.gz``; None (and a RuntimeWarning) if it is another MuJoCo
    version's; `ConfigError` if it is damaged."""
    import gzip
    import tempfile

    from mjnmpc._mujoco import mujoco

    try:
        data = gzip.decompress(mjb.read_bytes())
    except (OSError, EOFError) as exc:
        raise ConfigError("LOG_DIR", str(mjb), f"a readable plant.mjb.gz ({exc})") from None
    # MuJoCo's binary model starts with int32 ID 54321 and, fourth, its version header: a file
    # without the ID is damaged, not from another version (the fallback is for a real other
    # version only)
    head = np.frombuffer(data[:16], dtype="<i4") if len(data) >= 16 else np.zeros(0)
    if len(head) < 4 or head[0] != 54321:
        raise ConfigError(
            "LOG_DIR",
            str(mjb),
            "a plant.mjb.gz holding a MuJoCo binary model (it is damaged: no model header)",
        )
    same_version = int(head[3]) == int(getattr(mujoco, "mjVERSION_HEADER", head[3]))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "plant.mjb")
        path.write_bytes(data)
        said: list[str] = []  # MuJoCo's own warnings about the file: into the error line,
        previous = mujoco.get_mju_user_warning()  # not printed over the terminal
        mujoco.set_mju_user_warning(lambda msg: said.append(str(msg).strip()))
        try:
            return mujoco.MjModel.from_binary_path(str(path))
        except Exception as exc:  # another MuJoCo version's binary format: rebuilt instead
            if same_version:  # this MuJoCo's own format, unreadable: damaged
                text = said[0] if said else str(exc)
                why = (text.strip().splitlines() or [type(exc).__name__])[0]
                raise ConfigError(
                    "LOG_DIR",
                    str(mjb),
                    f"an undamaged plant.mjb.gz (MuJoCo cannot read it: {why})",
                ) from None
        finally:
            mujoco.set_mju_user_warning(previous)
    import warnings

    warnings.warn(
        f"{mjb} could not be read (another MuJoCo version?): replaying the run's robot with "
        "the log's spheres instead",
        RuntimeWarning,
        stacklevel=3,
    )
    return None


def _rebuilt_plant(log_dir: str | Path, log: Mapping[str, np.ndarray]) -> mujoco.MjModel:
    """The run's bundled robot with the log's spheres (a user's MJCF file may have moved: a
    run of another robot needs its saved plant)."""
    from mjnmpc.robot.catalog import bundled_robots, mjcf_robot, paper_robot
    from mjnmpc.sim.plant import build_model
    from mjnmpc.world.obstacles import SphereObstacle

    name = str(log.get("robot", "arm4dof"))
    bundled = bundled_robots()
    if name not in bundled:
        raise ConfigError(
            "LOG_DIR",
            str(log_dir),
            f"a run with its plant.mjb.gz (robot {name!r} "
            "is not bundled, so the replay needs the saved plant)",
        )
    mjcf = bundled[name]
    robot = paper_robot() if mjcf is None else mjcf_robot(mjcf)
    obs = [
        SphereObstacle(tuple(c), float(r), tuple(v))
        for c, r, v in zip(
            log["obstacle_centres"], log["obstacle_radii"], log["obstacle_velocities"]
        )
    ]
    model = build_model(robot, obstacles=obs)
    if "q_fine" in log and np.ndim(log["q_fine"]) == 2 and log["q_fine"].shape[1] != model.nq:
        raise ConfigError(
            "LOG_DIR",
            str(log_dir),
            f"a log of {model.nq} joints for robot {name!r} (it has {log['q_fine'].shape[1]})",
        )
    return model


def plant_model(log_dir: str | Path, log: Mapping[str, np.ndarray]) -> mujoco.MjModel:
    """The plant's model saved with the run (``plant.mjb.gz``), else the run's bundled robot with
    the log's spheres (a log without it, or one from another MuJoCo version: a RuntimeWarning)."""
    mjb = Path(log_dir) / "plant.mjb.gz"
    if mjb.is_file():
        model = _saved_plant(mjb)
        if model is not None:
            return model
    return _rebuilt_plant(log_dir, log)
