"""The closed loop: the controller decides at its period, MuJoCo steps at its own timestep, the
command is held in between (zero-order hold). Owns time, logging and metrics.

Imports neither the renderer nor the plotter.
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass, replace

import numpy as np

from mjnmpc.control.base import Controller, Task
from mjnmpc.control.registry import make_controller
from mjnmpc.errors import ConfigError, RunInterrupted
from mjnmpc.model import robot_model
from mjnmpc.robot.params import FUZZY_BOUNDARY  # [m] Section V
from mjnmpc.scenario.model import Scenario
from mjnmpc.sim.plant import Plant

__all__ = [
    "RunResult",
    "RunInterrupted",
    "simulate",
    "FINE_PERIOD",
    "FUZZY_BOUNDARY",
]

FINE_PERIOD = 0.01  # [s] resolution of the fine log (tracking error between samples)


@dataclass
class RunResult:
    """What a run produced: ``log`` arrays (for log.npz) and ``metrics`` (for metrics.json)."""

    log: dict
    metrics: dict
    status: str = "completed"
    plant_mjb: bytes | None = None  # the plant's compiled model, for replays (`mjnmpc render`)


class _Interrupt(Exception):
    pass


HOLD_CHUNK = 20_000  # physics steps per call into MuJoCo: Ctrl-C is seen between calls


def simulate(
    scenario: Scenario,
    controller: Controller | None = None,
    *,
    progress=None,
    max_failure_rate: float = 0.5,
) -> RunResult:
    """Run ``scenario`` in closed loop. Ctrl-C or SIGTERM end the run early with the log of the
    samples completed so far (status ``interrupted``; before the first sample they raise
    `RunInterrupted`); a solver failure rate above ``max_failure_rate`` after 10 samples, or a
    MuJoCo warning (an unstable or reset simulation), ends it with status ``failed``.

    The log's per-sample arrays are preallocated and a sample's row is written only when its
    hold is complete, so an interrupted log is consistent: every array covers the same samples.

    Args:
        scenario: The validated scenario.
        controller: Defaults to the scenario's ``controller.kind``.
        progress: Optional callable ``(t, duration)`` called after every sample.
        max_failure_rate: Share of failed solves that ends the run.
    """
    fired = []

    def on_term(signum, frame):  # once: a second signal must not break the log being packed
        if not fired:
            fired.append(signum)
            raise _Interrupt()

    try:
        old = signal.signal(signal.SIGTERM, on_term)
    except ValueError:  # not in the main thread
        old = None
    try:
        return _simulate(scenario, controller, progress, max_failure_rate)
    except (KeyboardInterrupt, _Interrupt):  # during start-up (a cold compile)
        raise RunInterrupted("interrupted before the first sample: nothing to write") from None
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


def _simulate(scenario, controller, progress, max_failure_rate) -> RunResult:
    settings = {k: v for k, v in scenario.controller.items() if k != "kind"}
    if controller is None:
        controller = make_controller(
            scenario.controller["kind"], settings, config=getattr(scenario, "nmpc_config", None)
        )
    plant = Plant(
        scenario.robot, scenario.obstacles, timestep=scenario.timestep, shapes=scenario.shapes
    )
    plant.reset(scenario.initial_joints)
    model = robot_model(scenario.planner_robot)
    task = Task(
        arm=scenario.planner_arm,
        reference=scenario.reference,
        obstacles=scenario.planner_obstacles,
        settings=scenario.controller,  # the scenario's own read-only table
        model=model,
        robot=scenario.planner_robot,
    )
    controller.reset(task)
    period = float(controller.period)
    n_hold = round(period / plant.timestep)
    if n_hold < 1 or abs(n_hold * plant.timestep - period) > 1e-9:
        raise ConfigError(
            "controller.period", period, f"a whole multiple of plant.timestep = {plant.timestep} s"
        )
    n_fine = max(1, round(FINE_PERIOD / plant.timestep))
    n_samples = int(np.ceil(scenario.duration / period - 1e-9))
    nq = scenario.robot.nq
    lo, hi = scenario.robot.ctrl_min, scenario.robot.ctrl_max

    # preallocated log: row k is written when sample k's hold is complete
    rec = {
        "t": np.arange(n_samples) * period,
        "q": np.empty((n_samples, nq)),
        "qd": np.empty((n_samples, nq)),
        "voltages": np.empty((n_samples, nq)),
        "ee": np.empty((n_samples, 3)),
        "clearance": np.empty(n_samples),
        "solve_time": np.empty(n_samples),
        "iterations": np.empty(n_samples, dtype=int),
        "success": np.empty(n_samples, dtype=bool),
        "fallback": np.empty(n_samples, dtype=bool),
        "Q": [],
        "R": [],
    }
    n_per = -(-n_hold // n_fine)  # fine rows per sample (every n_fine-th physics step)
    fine = {
        "t_fine": np.empty(n_samples * n_per),
        "q_fine": np.empty((n_samples * n_per, nq)),
        "clearance_fine": np.empty(n_samples * n_per),
    }
    fine_at = np.arange(0, n_hold, n_fine)
    collision_steps = 0
    min_clear = np.inf
    min_clear_t = None  # [s] when the minimum clearance occurs
    warnings = 0
    invalid_commands = 0
    failures = 0
    done = 0  # samples completed
    status = "completed"
    t_controller = t_plant = 0.0
    wall0 = time.perf_counter()
    try:
        for k in range(n_samples):
            # Sample times are k T exactly (MuJoCo's time accumulates rounding over steps).
            m = replace(plant.measure(), t=rec["t"][k])
            before = getattr(controller, "last_info", None)
            tc = time.perf_counter()
            crashed = False
            try:
                v = np.asarray(controller.compute(m), dtype=float).ravel()
            except (KeyboardInterrupt, _Interrupt):
                raise
            except Exception:  # a user controller may fail: contain it, count it, hold zero
                v = np.full(nq, np.nan)
                crashed = True
            dt_compute = time.perf_counter() - tc
            t_controller += dt_compute
            info = getattr(controller, "last_info", None)
            if v.shape != (nq,) or not np.all(np.isfinite(v)):
                invalid_commands += 1
                v = np.zeros(nq)
            if np.any(v > hi) or np.any(v < lo):
                invalid_commands += 1
                v = np.clip(v, lo, hi)
            fallback = bool(getattr(info, "fallback", False))
            ok = not crashed and bool(getattr(info, "success", True)) and not fallback
            tp = time.perf_counter()
            r = _hold(plant, v, n_hold)
            t_plant += time.perf_counter() - tp
            # the sample is complete: write its row
            rec["q"][k] = m.q
            rec["qd"][k] = m.qd
            rec["voltages"][k] = v
            rec["ee"][k] = m.ee
            # a controller that reports no new solve time (a plug-in) is timed around compute()
            fresh = info is not None and info is not before and hasattr(info, "solve_time")
            rec["solve_time"][k] = float(info.solve_time) if fresh else dt_compute
            rec["iterations"][k] = int(getattr(info, "iterations", 0))
            rec["success"][k] = ok
            rec["fallback"][k] = fallback
            rec["Q"].append(np.atleast_1d(np.asarray(getattr(info, "Q", [np.nan]), dtype=float)))
            rec["R"].append(np.atleast_1d(np.asarray(getattr(info, "R", [np.nan]), dtype=float)))
            failures += 0 if ok else 1
            warnings += r["warnings"]
            clear = r["clearance"]
            collision_steps += int(np.sum(clear <= 0))
            i_min = int(np.argmin(clear))
            if clear[i_min] < min_clear:  # the first physics step at the run's minimum
                # on the sample clock (k T + i dt; MuJoCo's time accumulates rounding)
                min_clear = float(clear[i_min])
                min_clear_t = round(float(rec["t"][k]) + i_min * plant.timestep, 9)
            rec["clearance"][k] = clear[i_min]
            rows = slice(k * n_per, (k + 1) * n_per)
            fine["t_fine"][rows] = r["t"][fine_at]
            fine["q_fine"][rows] = r["q"][fine_at]
            fine["clearance_fine"][rows] = np.minimum.reduceat(clear, fine_at)
            done = k + 1
            if progress is not None:
                progress(plant.time, scenario.duration)
            if r["warnings"]:  # MuJoCo reset an unstable simulation, or ran out of room
                status = "failed"
                break
            if k >= 10 and failures / (k + 1) > max_failure_rate:
                status = "failed"
                break
    except (KeyboardInterrupt, _Interrupt):
        status = "interrupted"
        # the sample in progress is dropped: its hold may not have finished
    wall = time.perf_counter() - wall0
    if status != "interrupted":  # (an interrupted hold may have stopped anywhere)
        # the final state, which no hold has checked yet
        final_clear = plant.distances()
        if final_clear.size:
            if float(final_clear.min()) < min_clear:
                min_clear, min_clear_t = float(final_clear.min()), round(done * period, 9)
            collision_steps += int(np.sum(final_clear.min() <= 0))

    log = _pack(rec, fine, done, n_per, scenario, model)
    metrics = _metrics(
        log,
        scenario,
        controller,
        status,
        collision_steps,
        (min_clear, min_clear_t),
        wall,
        warnings,
        invalid_commands,
        failures,
    )
    solver = float(np.sum(log["solve_time"]))
    metrics["wall_time_split_s"] = {
        "solver": solver,
        "controller_glue": max(t_controller - solver, 0.0),
        "mujoco": t_plant,
        "loop_glue": max(wall - t_controller - t_plant, 0.0),
    }
    return RunResult(log=log, metrics=metrics, status=status, plant_mjb=plant.to_mjb())


def _hold(plant: Plant, v, n_steps: int) -> dict:
    """`Plant.hold` in pieces of at most `HOLD_CHUNK` steps (a signal is handled between them)."""
    if n_steps <= HOLD_CHUNK:
        return plant.hold(v, n_steps)
    parts = []
    for start in range(0, n_steps, HOLD_CHUNK):
        parts.append(plant.hold(v, min(HOLD_CHUNK, n_steps - start)))
    out = {key: np.concatenate([p[key] for p in parts]) for key in ("t", "q", "qd", "clearance")}
    out["warnings"] = sum(p["warnings"] for p in parts)
    return out


def _ragged(xs) -> np.ndarray:
    """Rows of different lengths (the weights per sample) as one array, NaN-padded."""
    out = np.full((len(xs), max((len(x) for x in xs), default=0)), np.nan)
    for i, x in enumerate(xs):
        out[i, : len(x)] = x
    return out


def _pack(rec, fine, done: int, n_per: int, scenario: Scenario, model) -> dict:
    """The log of the ``done`` completed samples (every array covers the same samples)."""
    log = {
        key: rec[key][:done].copy()
        for key in (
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
    }
    log["ref"] = (
        scenario.reference.position_at(log["t"]).reshape(-1, 3) if done else np.zeros((0, 3))
    )
    log["Q"] = _ragged(rec["Q"][:done])
    log["R"] = _ragged(rec["R"][:done])
    tf = fine["t_fine"][: done * n_per].copy()
    qf = fine["q_fine"][: done * n_per].copy()
    log["t_fine"] = tf
    log["q_fine"] = qf
    # the planner model's tool point (the paper arm's Eq. 1; the MJCF twin's site)
    log["ee_fine"] = model.fk_np(qf) if len(qf) else np.zeros((0, 3))
    n_caps = len(scenario.robot.capsule_geoms)
    log["capsules"] = (
        model.capsule_points(log["q"]) if len(log["q"]) else np.zeros((0, n_caps, 2, 3))
    )  # per sample, for the posture plots
    log["capsule_radii"] = np.asarray(model.capsule_radii, dtype=float)
    log["joint_names"] = np.array(scenario.robot.joint_names)
    log["robot"] = np.array(scenario.robot.name)
    log["ref_fine"] = scenario.reference.position_at(tf) if len(tf) else np.zeros((0, 3))
    log["clearance_fine"] = fine["clearance_fine"][: done * n_per].copy()
    obs = scenario.obstacles
    log["obstacle_centres"] = np.array([o.centre for o in obs]).reshape(-1, 3)
    log["obstacle_velocities"] = np.array([o.velocity for o in obs]).reshape(-1, 3)
    log["obstacle_radii"] = np.array([o.radius for o in obs])
    cover = scenario.planner_obstacles[len(obs) :]  # the shapes' sphere covers
    log["cover_centres"] = np.array([s.centre for s in cover]).reshape(-1, 3)  # the planner's view
    log["cover_radii"] = np.array([s.radius for s in cover])
    log["waypoints"] = scenario.reference.waypoints
    log["closed"] = np.array(scenario.reference.closed)
    log["period"] = np.array(scenario.period if "period" in scenario.controller else np.nan)
    return log


def _percentile(x, p):
    return float(np.percentile(x, p)) if len(x) else float("nan")


def _metrics(
    log, scenario, controller, status, collision_steps, min_clear, wall, warnings, invalid, failures
) -> dict:
    min_clear, min_clear_t = min_clear  # [m], and when [s] (its first physics step)
    err = np.linalg.norm(log["ee_fine"] - log["ref_fine"], axis=1)
    away = log["clearance_fine"] > FUZZY_BOUNDARY
    st = log["solve_time"] * 1e3
    sim_time = float(log["t_fine"][-1] + FINE_PERIOD) if len(log["t_fine"]) else 0.0
    kind = scenario.controller.get("kind", "fixed")
    return {
        "scenario": scenario.name,
        "controller": kind if isinstance(kind, str) else type(controller).__name__,
        "status": status,
        "rms_tracking_error_m": float(np.sqrt(np.mean(err**2))) if len(err) else float("nan"),
        "max_tracking_error_m": float(err.max()) if len(err) else float("nan"),
        "rms_tracking_error_away_m": float(np.sqrt(np.mean(err[away] ** 2)))
        if away.any()
        else float("nan"),
        "rms_tracking_error_near_m": float(np.sqrt(np.mean(err[~away] ** 2)))
        if (~away).any()
        else float("nan"),
        "min_clearance_m": float(min_clear) if np.isfinite(min_clear) else None,
        "min_clearance_time_s": min_clear_t if np.isfinite(min_clear) else None,
        "collisions": int(collision_steps),
        # the same as a time (collisions counts physics steps, so it scales with the step)
        "contact_time_s": int(collision_steps) * float(scenario.timestep),
        "solve_time_ms": {
            "median": _percentile(st, 50),
            "p95": _percentile(st, 95),
            "max": float(st.max()) if len(st) else float("nan"),
        },
        "solver_failures": int(failures),
        "invalid_commands": int(invalid),
        "samples": int(len(log["t"])),
        "mujoco_warnings": int(warnings),
        "sim_time_s": sim_time,
        "wall_time_s": float(wall),
        "realtime_factor": sim_time / wall if wall > 0 else float("nan"),
    }
