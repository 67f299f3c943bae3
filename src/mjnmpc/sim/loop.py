"""The closed loop: the controller decides at its period, MuJoCo steps at its own timestep, the
command is held in between (zero-order hold). Owns time; the log and the metrics are kept by
`mjnmpc.sim.recorder`. Imports neither the renderer nor the plotter: a viewer watches through
an `Observer`.

Signals (`mjnmpc.signals`): the run handles Ctrl-C and SIGTERM in the deferred mode, acting on
them between samples (and between the pieces of a long hold); never inside CasADi or MuJoCo.
"""

from __future__ import annotations

import numbers
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mjnmpc import signals
from mjnmpc.control.base import Controller, Task
from mjnmpc.control.config import MAX_PERIOD
from mjnmpc.control.registry import make_controller
from mjnmpc.errors import ConfigError, ControllerError, RunInterrupted, first_line
from mjnmpc.model import robot_model
from mjnmpc.robot.params import FUZZY_BOUNDARY  # [m] Section V
from mjnmpc.scenario.model import Scenario
from mjnmpc.sim.plant import Plant
from mjnmpc.sim.recorder import FINE_PERIOD, Recorder, read_info
from mjnmpc.types import Measurement

__all__ = [
    "FINE_PERIOD",
    "FUZZY_BOUNDARY",
    "HOLD_CHUNK",
    "Observer",
    "RunInterrupted",
    "RunResult",
    "simulate",
]

HOLD_CHUNK = 20_000  # physics steps per call into MuJoCo: a signal is acted on between calls


@dataclass
class RunResult:
    """What a run produced: ``log`` arrays (for log.npz) and ``metrics`` (for metrics.json)."""

    log: dict
    metrics: dict
    status: str = "completed"
    plant_mjb: bytes | None = None  # the plant's compiled model, for replays (`mjnmpc render`)


class Observer:
    """Watches a run (a live viewer, a progress display): `start` once start-up is done,
    `sample` after each sample's hold, `stop` when the loop ends. Subclass it and override what
    you need; the methods run in the loop, so the time they take is the run's."""

    def start(self, plant: Plant, scenario: Scenario) -> None:
        """Start-up is done: ``plant`` is at the initial state, about to run."""

    def sample(self, k: int, hold: Mapping[str, np.ndarray]) -> None:
        """Sample ``k``'s hold is complete: ``hold`` holds its per-physics-step ``t`` [s],
        ``q`` [rad], ``qd`` [rad/s] and ``clearance`` [m] (`mjnmpc.sim.plant.Plant.hold`)."""

    def stop(self, status: str) -> None:
        """The loop ended with ``status`` (``completed``, ``interrupted``, ``failed``)."""


@dataclass
class _Setup:
    """What start-up built."""

    scenario: Scenario
    controller: Any
    plant: Plant
    model: Any
    period: float  # [s]
    n_hold: int  # physics steps per sample
    recorder: Recorder
    lo: np.ndarray  # [V] the motors' range
    hi: np.ndarray
    bounds: tuple[list[float], list[float]]  # lo, hi as floats (`_command`)


def simulate(
    scenario: Scenario,
    controller: Controller | Any | None = None,
    *,
    progress: Callable[[float, float], None] | None = None,
    max_failure_rate: float = 0.5,
    observers: Sequence[Observer] = (),
) -> RunResult:
    """Run ``scenario`` in closed loop. Ctrl-C or SIGTERM end the run early with the log of the
    samples completed so far (status ``interrupted``); before the first sample is complete they
    raise `RunInterrupted`. A solver failure rate above ``max_failure_rate`` after 10 samples,
    or a MuJoCo warning (an unstable or reset simulation), ends it with status ``failed``.

    A controller's ``compute()`` that raises an `Exception`, returns no valid command, or
    reports a broken ``last_info`` is contained: the sample counts as a failed solve (zero
    volts held for a missing command) and the first such error is ``metrics["controller_error"]``.

    Args:
        scenario: The validated scenario.
        controller: Defaults to the scenario's ``controller.kind``.
        progress: Optional callable ``(t, duration)`` [s] called after every sample.
        max_failure_rate: Share of failed solves that ends the run.
        observers: `Observer`s of the run (a live viewer).

    Raises:
        ConfigError: The controller's ``period`` is not a whole multiple of the plant's
            timestep in (0, 10] s.
        ControllerError: ``reset()`` raised, or ``compute()`` raised `SystemExit`; its
            ``result`` holds the log so far (None before the first sample).
        RunInterrupted: Ctrl-C or SIGTERM before the first sample was complete.
    """
    with signals.deferred():
        try:
            setup = _start(scenario, controller)
        except KeyboardInterrupt:  # `mjnmpc.signals.Interrupted` at a safe point
            raise RunInterrupted("interrupted during start-up: nothing was written") from None
        status, error, wall, split = _loop(setup, progress, max_failure_rate, observers)
        result = _finish(setup, status, wall, split)
    if error is not None:
        raise ControllerError(error, result if result.metrics["samples"] else None)
    if status == "interrupted" and not result.metrics["samples"]:
        raise RunInterrupted("interrupted before the first sample: nothing was written")
    return result


def _start(scenario: Scenario, controller: Any) -> _Setup:
    """Build the controller, the plant and the planner's model; reset; check the period."""
    signals.check()
    if controller is None:
        settings = {k: v for k, v in scenario.controller.items() if k != "kind"}
        controller = make_controller(
            scenario.controller["kind"], settings, config=getattr(scenario, "nmpc_config", None)
        )
    signals.check()
    if scenario.robot is None or scenario.planner_robot is None:  # not from load_scenario
        raise ConfigError("robot", None, "a validated scenario (mjnmpc.load_scenario)")
    plant = Plant(
        scenario.robot, scenario.obstacles, timestep=scenario.timestep, shapes=scenario.shapes
    )
    plant.reset(scenario.initial_joints)
    signals.check()
    model = robot_model(scenario.planner_robot)
    task = Task(
        arm=scenario.planner_arm,
        reference=scenario.reference,
        obstacles=scenario.planner_obstacles,
        settings=scenario.controller,  # the scenario's own read-only table
        model=model,
        robot=scenario.planner_robot,
    )
    try:
        controller.reset(task)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # a plug-in's reset(): its error, in one line
        raise ControllerError(f"controller.reset(): raised {_what(exc)}") from None
    signals.check()
    period, n_hold = _period(controller, plant.timestep)
    n_samples = int(np.ceil(scenario.duration / period - 1e-9))
    robot = plant.robot  # the scenario's (`Scenario.robot`)
    recorder = Recorder(n_samples, period, robot.nq, n_hold, plant.timestep)
    lo, hi = robot.ctrl_min, robot.ctrl_max
    bounds = (np.asarray(lo, dtype=float).tolist(), np.asarray(hi, dtype=float).tolist())
    return _Setup(scenario, controller, plant, model, period, n_hold, recorder, lo, hi, bounds)


def _what(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {first_line(exc)}" if str(exc) else type(exc).__name__


def _period(controller: Any, timestep: float) -> tuple[float, int]:
    """The controller's period T [s] (after ``reset``) and the physics steps of one hold."""
    period = getattr(controller, "period", None)
    real = isinstance(period, numbers.Real) and not isinstance(period, (bool, np.bool_))
    if not real or not 0 < float(period) <= MAX_PERIOD:  # type: ignore[arg-type]
        raise ConfigError(
            "controller.period", period, f"a time in (0, {MAX_PERIOD:g}] s (the schema's bound)"
        )
    period = float(period)  # type: ignore[arg-type]
    n_hold = round(period / timestep)
    if n_hold < 1 or abs(n_hold * timestep - period) > 1e-9:
        raise ConfigError(
            "controller.period", period, f"a whole multiple of plant.timestep = {timestep} s"
        )
    return period, n_hold


def _loop(s: _Setup, progress, max_failure_rate: float, observers) -> tuple:
    """The samples, until the end, a failure, an interruption or a broken controller.
    Returns the status, the controller's error (or None), the wall time [s] and its split."""
    rec, plant, scenario = s.recorder, s.plant, s.scenario
    for o in observers:
        o.start(plant, scenario)
    status, error = "completed", None
    clock = {"controller": 0.0, "plant": 0.0}
    wall0 = time.perf_counter()
    try:
        for k in range(len(rec.t)):
            signals.check()
            hold = _sample(s, k, clock)
            if progress is not None:
                progress(plant.time, scenario.duration)
            for o in observers:
                o.sample(k, hold)
            if hold["warnings"]:  # MuJoCo reset an unstable simulation, or ran out of room
                status = "failed"
                break
            if k >= 10 and rec.failures / (k + 1) > max_failure_rate:
                status = "failed"
                break
    except KeyboardInterrupt:  # Ctrl-C, SIGTERM (`mjnmpc.signals.Interrupted`)
        status = "interrupted"  # the sample in progress is dropped: its hold may not have ended
    except ControllerError as exc:  # compute() raised SystemExit: the run cannot go on
        status, error = "failed", str(exc)
        rec.note_error(error)
    finally:
        wall = time.perf_counter() - wall0
        for o in observers:
            o.stop(status)
    return status, error, wall, clock


def _sample(s: _Setup, k: int, clock: dict) -> Mapping:
    """One control sample: measure, decide, hold; its row recorded. Returns the hold."""
    rec, plant, controller = s.recorder, s.plant, s.controller
    # Sample times are k T exactly (MuJoCo's time accumulates rounding over steps).
    m = plant.measure(rec.t[k])
    before = _last_info(controller, rec)
    tc = time.perf_counter()
    v, crashed = _compute(controller, m, rec)
    dt_compute = time.perf_counter() - tc
    clock["controller"] += dt_compute
    info = read_info(_last_info(controller, rec), before, dt_compute)
    if info.error is not None:
        rec.note_error(info.error)
    v = _command(v, s)
    ok = not crashed and info.success and not info.fallback
    tp = time.perf_counter()
    hold = _hold(plant, v, s.n_hold)
    clock["plant"] += time.perf_counter() - tp
    rec.add(k, m, v, info, ok, hold)  # the sample is complete: its row
    return hold


def _last_info(controller: Any, rec: Recorder) -> object:
    try:
        return getattr(controller, "last_info", None)
    except Exception as exc:  # a property of a plug-in that raises
        rec.note_error(f"controller.last_info: raised {_what(exc)}")
        return None


def _compute(controller: Any, m: Measurement, rec: Recorder) -> tuple[np.ndarray | None, bool]:
    """``controller.compute(m)`` as an array, or None and True if it raised (contained)."""
    try:
        return np.asarray(controller.compute(m), dtype=float), False
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # a user controller may fail: contain it, count it, hold zero
        rec.note_error(f"controller.compute(): raised {_what(exc)} at t = {m.t:g} s")
        return None, True
    except BaseException as exc:  # SystemExit, GeneratorExit: the run ends, its log kept
        raise ControllerError(
            f"controller.compute(): raised {_what(exc)} at t = {m.t:g} s; the run stopped"
        ) from None


def _command(v: np.ndarray | None, s: _Setup) -> np.ndarray:
    """The voltages [V] to hold: ``v`` if it is one per joint and finite, clipped to the
    motors' range; zero otherwise (counted as an invalid command)."""
    rec, nq, lo, hi = s.recorder, len(s.lo), s.lo, s.hi
    if v is not None and v.shape == (nq,):  # the usual case, checked once (NaN fails both)
        if all(a <= x <= b for a, x, b in zip(s.bounds[0], v.tolist(), s.bounds[1])):
            return v  # finite and in range (compared as floats: ~1 us less than as arrays)
    if v is not None and v.shape != (nq,):
        if v.ndim == 0 and nq == 1:
            v = v.reshape(1)
        else:
            rec.note_error(
                str(ConfigError("controller.compute()", f"shape {v.shape}", f"{nq} voltages"))
            )
    if v is None or v.shape != (nq,) or not np.isfinite(v).all():
        rec.invalid_commands += 1
        v = np.zeros(nq)
    if (v > hi).any() or (v < lo).any():
        rec.invalid_commands += 1
        v = np.clip(v, lo, hi)
    return v


def _hold(plant: Plant, v: np.ndarray, n_steps: int) -> Mapping:
    """`Plant.hold` in pieces of at most `HOLD_CHUNK` steps (a signal is acted on between)."""
    if n_steps <= HOLD_CHUNK:
        return plant.hold(v, n_steps)
    parts = []
    for start in range(0, n_steps, HOLD_CHUNK):
        if start:
            signals.check()
        parts.append(plant.hold(v, min(HOLD_CHUNK, n_steps - start)))
    keys = ("t", "q", "qd", "clearance", "joint_limit")
    out: dict[str, Any] = {
        key: np.concatenate([p[key] for p in parts]) for key in keys if key in parts[0]
    }
    out["warnings"] = sum(p["warnings"] for p in parts)
    return out


def _finish(s: _Setup, status: str, wall: float, clock: dict) -> RunResult:
    """The log, the metrics with the split of the wall time, and the plant for replays."""
    rec, scenario = s.recorder, s.scenario
    if status != "interrupted":  # (an interrupted hold may have stopped anywhere)
        rec.final_state(s.plant.distances(), s.period)  # which no hold has checked yet
    log = rec.log(scenario, s.model)
    kind = scenario.controller.get("kind", "fixed")
    name = kind if isinstance(kind, str) else type(s.controller).__name__
    metrics = rec.metrics(log, scenario, name, status, wall)
    solver = float(np.sum(log["solve_time"]))
    metrics["wall_time_split_s"] = {
        "solver": solver,
        "controller_glue": max(clock["controller"] - solver, 0.0),
        "mujoco": clock["plant"],
        "loop_glue": max(wall - clock["controller"] - clock["plant"], 0.0),
    }
    return RunResult(log=log, metrics=metrics, status=status, plant_mjb=s.plant.to_mjb())
