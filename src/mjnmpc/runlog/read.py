"""Reading a run back: ``log.npz`` checked before anything works on it (`load_log`), and the
plant's compiled model saved with the run (`plant_model`), for the figures and replays."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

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


def _headers(path: Path) -> dict:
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


def _check_log(log: dict, where: str) -> None:
    """A run log's arrays agree: numeric, finite where a run writes finite values, the per-sample
    arrays with one row per ``t``, the fine arrays with one per ``t_fine``, times increasing."""

    def bad(what):
        return ConfigError("LOG_DIR", where, f"a run log as mjnmpc run writes it ({what})")

    for k, v in log.items():
        if v.dtype.kind not in "biufU" and v.dtype != np.bool_:
            raise bad(f"'{k}' has dtype {v.dtype}")
    for k in (*_PER_SAMPLE, *_PER_FINE, "q_fine", "ee", "ref"):
        if k in log and log[k].dtype.kind not in "biuf":
            raise bad(f"'{k}' is not numeric")
    t, tf = log["t"], log["t_fine"]
    for name, v in (("t", t), ("t_fine", tf)):
        if v.ndim != 1:
            raise bad(f"'{name}' has shape {v.shape}, not one row per time")
        if len(v) > MAX_LOG_ROWS:
            raise bad(f"'{name}' has {len(v)} rows, more than {MAX_LOG_ROWS}")
        if not np.all(np.isfinite(v)) or (len(v) and (v[0] < 0 or v[-1] > MAX_LOG_TIME)):
            raise bad(f"'{name}' holds times outside [0, {MAX_LOG_TIME:g}] s")
        if len(v) > 1 and not np.all(np.diff(v) > 0):
            raise bad(f"'{name}' does not increase")
    nq = log["q"].shape[1] if log["q"].ndim == 2 else None
    if nq is None or nq < 1:
        raise bad(f"'q' has shape {log['q'].shape}, not (samples, joints)")
    for k in ("q", "qd", "voltages"):
        if log[k].shape != (len(t), nq):
            raise bad(f"'{k}' has shape {log[k].shape}, 't' has {len(t)} rows and 'q' {nq} joints")
    for k in ("q", "qd"):
        if not np.all(np.isfinite(log[k])):
            raise bad(f"'{k}' holds NaN or inf")
    for k in ("ee", "ref"):
        if k in log and log[k].shape != (len(t), 3):
            raise bad(f"'{k}' has shape {log[k].shape}, not ({len(t)}, 3)")
    for k, width in (("ee_fine", 3), ("ref_fine", 3), ("q_fine", nq)):
        if k in log:
            if log[k].shape != (len(tf), width):
                raise bad(f"'{k}' has shape {log[k].shape}, not ({len(tf)}, {width})")
            if not np.all(np.isfinite(log[k])):
                raise bad(f"'{k}' holds NaN or inf")
    for k, n in (("clearance", len(t)), ("solve_time", len(t)), ("clearance_fine", len(tf))):
        if k in log and log[k].shape != (n,):
            raise bad(f"'{k}' has shape {log[k].shape}, not ({n},)")
    if "capsules" in log and (
        log["capsules"].ndim != 4
        or log["capsules"].shape[0] != len(t)
        or log["capsules"].shape[2:] != (2, 3)
    ):
        raise bad(f"'capsules' has shape {log['capsules'].shape}, not ({len(t)}, K, 2, 3)")


def load_log(log_dir: str | Path) -> dict:
    """Read ``LOG_DIR/log.npz`` and check it (`_check_log`): a missing, damaged or foreign log is
    one `ConfigError` line, before plot or render work on it."""
    path = Path(log_dir) / "log.npz"
    if not path.is_file():
        raise ConfigError("LOG_DIR", str(log_dir), "a run directory containing log.npz")
    try:
        heads = _headers(path)
        for k, (shape, dtype) in heads.items():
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


def plant_model(log_dir: str | Path, log: dict) -> mujoco.MjModel:
    """The plant's model saved with the run (``plant.mjb.gz``), else the run's bundled robot with
    the log's spheres (a log without it, or one from another MuJoCo version: a RuntimeWarning)."""
    from mjnmpc._mujoco import mujoco

    mjb = Path(log_dir) / "plant.mjb.gz"
    if mjb.is_file():
        import gzip
        import tempfile

        try:
            data = gzip.decompress(mjb.read_bytes())
        except (OSError, EOFError) as exc:
            raise ConfigError("LOG_DIR", str(mjb), f"a readable plant.mjb.gz ({exc})") from None
        # MuJoCo's binary model starts with int32 ID 54321 and, fourth, its version header: a
        # file without the ID is damaged, not from another version (the fallback below is for
        # a real other version only)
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
            except Exception as exc:  # another MuJoCo version's binary format: rebuild below
                exc = said[0] if said else exc
                if same_version:  # this MuJoCo's own format, unreadable: damaged
                    why = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
                    raise ConfigError(
                        "LOG_DIR",
                        str(mjb),
                        f"an undamaged plant.mjb.gz (MuJoCo cannot read it: {why})",
                    ) from None
                import warnings

                warnings.warn(
                    f"{mjb} could not be read (another MuJoCo version?): replaying the "
                    "run's robot with the log's spheres instead",
                    RuntimeWarning,
                    stacklevel=2,
                )
            finally:
                mujoco.set_mju_user_warning(previous)
    from mjnmpc.robot.catalog import bundled_robots, mjcf_robot, paper_robot
    from mjnmpc.sim.plant import build_model
    from mjnmpc.world.obstacles import SphereObstacle

    # the run's own robot when it is a bundled one (a user's MJCF file may have moved: refuse)
    name = str(log.get("robot", "arm4dof"))
    bundled = bundled_robots()
    if name not in bundled:
        raise ConfigError(
            "LOG_DIR",
            str(log_dir),
            f"a run with its plant.mjb.gz (robot {name!r} "
            "is not bundled, so the replay needs the saved plant)",
        )
    robot = paper_robot() if bundled[name] is None else mjcf_robot(bundled[name])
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
