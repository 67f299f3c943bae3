"""What a run records: the preallocated log, its metrics and the final state, and the check of
what a controller reports about each command (`read_info`).

The per-sample arrays are preallocated and sample k's row is written only when its hold is
complete, so an interrupted log is consistent: every array covers the same samples, and the
fine arrays (every `FINE_PERIOD`) cover exactly those samples.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from mjnmpc.errors import ConfigError, first_line
from mjnmpc.robot.params import FUZZY_BOUNDARY  # [m] Section V
from mjnmpc.scenario.model import Scenario
from mjnmpc.types import ControlInfo, Measurement

__all__ = ["FINE_PERIOD", "MAX_ITERATIONS", "MAX_WEIGHTS", "Info", "Recorder", "read_info"]

FINE_PERIOD = 0.01  # [s] resolution of the fine log (tracking error between samples)
MAX_ITERATIONS = 10**9  # a reported iteration count above this is a bug (the log holds int64)
MAX_WEIGHTS = 10_000  # weights per sample (one per prediction step: the schema's Np <= 50)
_SAMPLE_KEYS = (
    "t",
    "q",
    "qd",
    "voltages",
    "ee",
    "clearance",
    "solve_time",
    "iterations",
    "success",
    "fallback",
)


class Info(NamedTuple):
    """A controller's report on one command (`mjnmpc.types.ControlInfo`), checked."""

    solve_time: float  # [s]
    iterations: int
    success: bool  # reported, and the report is whole
    fallback: bool
    Q: np.ndarray
    R: np.ndarray
    error: str | None  # the first field that broke the interface, as one line


def _bad(field: str, value: object, allowed: str) -> str:
    return str(ConfigError(f"controller.last_info.{field}", value, allowed))


def _flag(info: object, name: str, default: bool, errors: list[str]) -> bool:
    x = getattr(info, name, default)
    if x is True or x is False:  # the usual case first: this runs at every sample
        return x
    if isinstance(x, (bool, np.bool_)) or (isinstance(x, numbers.Integral) and x in (0, 1)):
        return bool(x)
    errors.append(_bad(name, x, "True or False"))
    return default


def _real(x: object) -> float | None:
    if type(x) is float:
        return x if math.isfinite(x) else None
    if isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_)):
        value = float(x)
        return value if math.isfinite(value) else None
    return None


def _weights(info: object, name: str, errors: list[str]) -> np.ndarray:
    x = getattr(info, name, [np.nan])
    if _plain_weights(x):
        return x  # type: ignore[return-value]  # (an ndarray: _plain_weights checks it)
    try:
        if isinstance(x, (str, bytes)):
            raise TypeError
        w = np.atleast_1d(np.asarray(x, dtype=float))
    except (TypeError, ValueError):
        w = None
    if w is None or w.ndim != 1 or w.size > MAX_WEIGHTS:
        errors.append(_bad(name, x, f"a 1-D array of at most {MAX_WEIGHTS} numbers"))
        return np.array([np.nan])
    return w


def read_info(info: object, before: object, compute_time: float) -> Info:
    """The report ``info`` (a controller's ``last_info`` after ``compute``), each field checked:
    a field of the wrong type or out of range is recorded as unknown (NaN weights, 0
    iterations, the measured time) and named in `Info.error`, and the sample is not a success.

    Args:
        info: ``controller.last_info`` after ``compute`` (None: a controller without reports).
        before: ``last_info`` before ``compute``: if ``info`` is that same object, its
            ``solve_time`` is an earlier sample's, and ``compute_time`` is recorded.
        compute_time: The wall time of ``compute`` [s].
    """
    if type(info) is ControlInfo and info is not before:  # the bundled controllers' reports
        plain = _plain_info(info)
        if plain is not None:
            return plain
    errors: list[str] = []
    try:
        fresh = info is not None and info is not before and hasattr(info, "solve_time")
        fallback = _flag(info, "fallback", False, errors)
        success = _flag(info, "success", True, errors)
        solve_time = _solve_time(info, compute_time, errors) if fresh else compute_time
        iterations = _iterations(info, errors)
        q, r = _weights(info, "Q", errors), _weights(info, "R", errors)
    except Exception as exc:  # a report whose attributes raise
        text = f"{type(exc).__name__}: {first_line(exc)}"
        nan = np.array([np.nan])
        return Info(compute_time, 0, False, False, nan, nan, f"controller.last_info: {text}")
    whole = not errors
    return Info(
        solve_time, iterations, success and whole, fallback, q, r, None if whole else errors[0]
    )


def _plain_info(info: ControlInfo) -> Info | None:
    """A fresh `ControlInfo` whose fields all have the types and ranges `read_info`'s checks
    pass unchanged (a float time >= 0, an int count, bools, 1-D float64 weights): its `Info`
    at once, the same as those checks give; None for anything else (checked field by field)."""
    t, n, ok, fb, q, r = (
        info.solve_time,
        info.iterations,
        info.success,
        info.fallback,
        info.Q,
        info.R,
    )
    if (
        type(t) is float
        and 0 <= t < math.inf
        and type(n) is int
        and 0 <= n <= MAX_ITERATIONS
        and (ok is True or ok is False)
        and (fb is True or fb is False)
        and _plain_weights(q)
        and _plain_weights(r)
    ):
        return Info(t, n, ok, fb, q, r, None)
    return None


def _plain_weights(x: object) -> bool:
    """What `_weights` returns as it is: np.atleast_1d(np.asarray(x, dtype=float)) is x."""
    return type(x) is np.ndarray and x.ndim == 1 and x.dtype == np.float64 and x.size <= MAX_WEIGHTS


def _solve_time(info: object, compute_time: float, errors: list[str]) -> float:
    x = info.solve_time  # type: ignore[attr-defined]
    t = _real(x)
    if t is None or t < 0:
        errors.append(_bad("solve_time", x, "a time >= 0 [s]"))
        return compute_time
    return t


def _iterations(info: object, errors: list[str]) -> int:
    x = getattr(info, "iterations", 0)
    if type(x) is int and 0 <= x <= MAX_ITERATIONS:
        return x
    n = _real(x)
    if n is None or n != int(n) or not 0 <= n <= MAX_ITERATIONS:
        errors.append(_bad("iterations", x, f"an integer in [0, {MAX_ITERATIONS:.0e}]"))
        return 0
    return int(n)


def _ragged(xs: list[np.ndarray]) -> np.ndarray:
    """Rows of different lengths (the weights per sample) as one array, NaN-padded."""
    out = np.full((len(xs), max((len(x) for x in xs), default=0)), np.nan)
    for i, x in enumerate(xs):
        out[i, : len(x)] = x
    return out


def _percentile(x: np.ndarray, p: float) -> float:
    return float(np.percentile(x, p)) if len(x) else float("nan")


class Recorder:
    """The log of one run, preallocated for ``n_samples`` samples of ``n_hold`` physics steps.

    Args:
        n_samples: Control samples of the run.
        period: The controller's period T [s].
        nq: Joints.
        n_hold: Physics steps per sample (T / timestep).
        timestep: The plant's physics step [s].
    """

    def __init__(self, n_samples: int, period: float, nq: int, n_hold: int, timestep: float):
        self.timestep = timestep
        n_fine = max(1, round(FINE_PERIOD / timestep))
        self.n_per = -(-n_hold // n_fine)  # fine rows per sample (every n_fine-th physics step)
        self.fine_at = np.arange(0, n_hold, n_fine)
        self._every = slice(0, n_hold, n_fine)  # the same rows as fine_at, by basic slicing
        self._one = n_fine == 1  # every physics step is a fine row
        self.t = np.arange(n_samples) * period
        self.rows: dict[str, Any] = {
            "t": self.t,
            "q": np.empty((n_samples, nq)),
            "qd": np.empty((n_samples, nq)),
            "voltages": np.empty((n_samples, nq)),
            "ee": np.empty((n_samples, 3)),
            "clearance": np.empty(n_samples),
            "solve_time": np.empty(n_samples),
            "iterations": np.empty(n_samples, dtype=int),
            "success": np.empty(n_samples, dtype=bool),
            "fallback": np.empty(n_samples, dtype=bool),
        }
        self.Q: list[np.ndarray] = []
        self.R: list[np.ndarray] = []
        rows = n_samples * self.n_per
        self.fine = {
            "t_fine": np.empty(rows),
            "q_fine": np.empty((rows, nq)),
            "clearance_fine": np.empty(rows),
        }
        self._row_arrays = tuple(  # (the dicts' arrays, for `add`'s every sample)
            self.rows[key]
            for key in (
                "q",
                "qd",
                "voltages",
                "ee",
                "solve_time",
                "iterations",
                "success",
                "fallback",
                "clearance",
            )
        )
        self._fine_arrays = tuple(self.fine.values())
        self.collision_steps = 0
        self.joint_limit_steps = 0  # plant steps with a joint at or past its range (#24 item 7)
        self.min_clear = np.inf
        self.min_clear_t: float | None = None  # [s] when the minimum clearance occurs
        self.warnings = 0
        self.invalid_commands = 0
        self.failures = 0
        self.done = 0  # samples completed
        self.error: str | None = None  # the first error of the controller, as one line

    def note_error(self, text: str) -> None:
        """Keep the controller's first error (a raised compute(), a broken report)."""
        if self.error is None:
            self.error = text

    def add(
        self, k: int, m: Measurement, v: np.ndarray, info: Info, ok: bool, hold: Mapping
    ) -> None:
        """Sample ``k`` is complete: its measurement ``m``, command ``v`` [V], the checked
        report ``info``, whether it counts as a success (``ok``), and the hold's per-step
        arrays (`mjnmpc.sim.plant.Plant.hold`)."""
        q, qd, volts, ee, solve_time, iterations, success, fallback, clearance = self._row_arrays
        q[k] = m.q
        qd[k] = m.qd
        volts[k] = v
        ee[k] = m.ee
        solve_time[k] = info.solve_time
        iterations[k] = info.iterations
        success[k] = ok
        fallback[k] = info.fallback
        self.Q.append(info.Q)
        self.R.append(info.R)
        self.failures += 0 if ok else 1
        self.warnings += hold["warnings"]
        clear = hold["clearance"]
        i_min = int(clear.argmin())
        least = clear[i_min]
        if not least > 0:  # some step touches (or NaN): count them (none when the least is > 0)
            self.collision_steps += int(np.count_nonzero(clear <= 0))
        self.joint_limit_steps += int(np.count_nonzero(hold.get("joint_limit", ())))
        if least < self.min_clear:  # the first physics step at the run's minimum
            # on the sample clock (k T + i dt; MuJoCo's time accumulates rounding)
            self.min_clear = float(least)
            self.min_clear_t = round(float(self.t[k]) + i_min * self.timestep, 9)
        clearance[k] = least
        fine = slice(k * self.n_per, (k + 1) * self.n_per)
        t_fine, q_fine, clearance_fine = self._fine_arrays
        t_fine[fine] = hold["t"][self._every]
        q_fine[fine] = hold["q"][self._every]
        # the least clearance of each fine row's physics steps (each step its own at n_fine 1)
        clearance_fine[fine] = clear if self._one else np.minimum.reduceat(clear, self.fine_at)
        self.done = k + 1

    def final_state(self, clear: np.ndarray, period: float) -> None:
        """The state after the last hold, which no hold has checked: its clearances [m]."""
        if clear.size:
            if float(clear.min()) < self.min_clear:
                self.min_clear, self.min_clear_t = float(clear.min()), round(self.done * period, 9)
            self.collision_steps += int(np.sum(clear.min() <= 0))

    def log(self, scenario: Scenario, model: Any) -> dict:
        """The log of the completed samples (every array covers the same samples)."""
        done = self.done
        log = {key: self.rows[key][:done].copy() for key in _SAMPLE_KEYS}
        ref = scenario.reference
        log["ref"] = ref.position_at(log["t"]).reshape(-1, 3) if done else np.zeros((0, 3))
        log["Q"] = _ragged(self.Q[:done])
        log["R"] = _ragged(self.R[:done])
        tf = self.fine["t_fine"][: done * self.n_per].copy()
        qf = self.fine["q_fine"][: done * self.n_per].copy()
        log["t_fine"] = tf
        log["q_fine"] = qf
        # the planner model's tool point (the paper arm's Eq. 1; the MJCF twin's site)
        log["ee_fine"] = model.fk_np(qf) if len(qf) else np.zeros((0, 3))
        robot = scenario.robot
        assert robot is not None  # a validated scenario has its robot
        n_caps = len(robot.capsule_geoms)
        log["capsules"] = (
            model.capsule_points(log["q"]) if len(log["q"]) else np.zeros((0, n_caps, 2, 3))
        )  # per sample, for the posture plots
        log["capsule_radii"] = np.asarray(model.capsule_radii, dtype=float)
        log["joint_names"] = np.array(robot.joint_names)
        log["robot"] = np.array(robot.name)
        log["ref_fine"] = ref.position_at(tf) if len(tf) else np.zeros((0, 3))
        log["clearance_fine"] = self.fine["clearance_fine"][: done * self.n_per].copy()
        log.update(_scene(scenario))
        return log

    def metrics(
        self, log: dict, scenario: Scenario, controller: str, status: str, wall: float
    ) -> dict:
        """``metrics.json`` of the run, from its ``log`` and the counts kept here."""
        err = np.linalg.norm(log["ee_fine"] - log["ref_fine"], axis=1)
        away = log["clearance_fine"] > FUZZY_BOUNDARY
        st = log["solve_time"] * 1e3
        sim_time = float(log["t_fine"][-1] + FINE_PERIOD) if len(log["t_fine"]) else 0.0
        finite = bool(np.isfinite(self.min_clear))
        return {
            "scenario": scenario.name,
            "controller": controller,
            "status": status,
            "rms_tracking_error_m": _rms(err),
            "max_tracking_error_m": float(err.max()) if len(err) else float("nan"),
            "rms_tracking_error_away_m": _rms(err[away]),
            "rms_tracking_error_near_m": _rms(err[~away]),
            "min_clearance_m": float(self.min_clear) if finite else None,
            "min_clearance_time_s": self.min_clear_t if finite else None,
            "collisions": int(self.collision_steps),
            # the same as a time (collisions counts physics steps, so it scales with the step)
            "contact_time_s": int(self.collision_steps) * float(scenario.timestep),
            "joint_limit_steps": int(self.joint_limit_steps),
            "solve_time_ms": {
                "median": _percentile(st, 50),
                "p95": _percentile(st, 95),
                "max": float(st.max()) if len(st) else float("nan"),
            },
            "solver_failures": int(self.failures),
            "invalid_commands": int(self.invalid_commands),
            "samples": int(len(log["t"])),
            "mujoco_warnings": int(self.warnings),
            "sim_time_s": sim_time,
            "wall_time_s": float(wall),
            "realtime_factor": sim_time / wall if wall > 0 else float("nan"),
            "controller_error": self.error,
        }


def _rms(err: np.ndarray) -> float:
    return float(np.sqrt(np.mean(err**2))) if len(err) else float("nan")


def _scene(scenario: Scenario) -> dict:
    """The scene's arrays of the log: obstacles, the planner's sphere covers, the path."""
    obs = scenario.obstacles
    cover = scenario.planner_obstacles[len(obs) :]  # the shapes' sphere covers
    return {
        "obstacle_centres": np.array([o.centre for o in obs]).reshape(-1, 3),
        "obstacle_velocities": np.array([o.velocity for o in obs]).reshape(-1, 3),
        "obstacle_radii": np.array([o.radius for o in obs]),
        "cover_centres": np.array([s.centre for s in cover]).reshape(-1, 3),  # the planner's view
        "cover_radii": np.array([s.radius for s in cover]),
        "waypoints": scenario.reference.waypoints,
        "closed": np.array(scenario.reference.closed),
        "period": np.array(scenario.period if "period" in scenario.controller else np.nan),
    }
