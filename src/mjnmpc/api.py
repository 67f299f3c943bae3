"""The Python API: load a scenario, change it, run it with any controller, and get the metrics
and the log back as objects that write, plot and render themselves.

Everything here is re-exported from `mjnmpc` (``mjnmpc.run``, ``mjnmpc.load_scenario``, ...)::

    import mjnmpc

    scenario = mjnmpc.load_scenario("paper-workspace", {"duration": 10})  # [s]
    run = mjnmpc.run(scenario)                       # the scenario's controller (fixed NMPC)
    print(run.status, run.metrics.rms_tracking_error_m, run.metrics.min_clearance_m)  # [m]
    print(run.log.t.shape, run.log.q.shape)          # per control sample: (n,), (n, nq)

    no_obstacle_term = mjnmpc.override(scenario, {"controller.R": 0.0})  # a new scenario
    fuzzy = mjnmpc.run(scenario, "fuzzy")            # the same scenario, another controller

    out = run.write("runs/quickstart")               # metrics.json, log.npz, plant.mjb.gz
    run.plot()                                       # the paper's figures, next to the log
    run.render(speed=4)                              # runs/quickstart/video.mp4 (needs OpenGL)

`run` does what ``mjnmpc run NAME --set KEY=VALUE`` does: for the same scenario and overrides
the metrics are the same (the timings aside), and `Run.write` writes the same files.

Scenarios are frozen (`mjnmpc.scenario.model.Scenario`); `override` re-validates ``scenario.raw`` with
the changes and returns a new one. Overrides are ``"section.key=value"`` strings (the value in
TOML syntax, as the CLI's ``--set``) or a mapping ``{"section.key": python_value}``.

A controller is a name (``"fixed"``, ``"fuzzy"``, an entry point of the ``mjnmpc.controllers``
group, ``"package.module:Class"``), a class (constructed with the scenario's ``[controller]``
settings), or an instance: a `mjnmpc.Controller` subclass or any object with a ``period`` [s],
``reset(task)`` and ``compute(measurement) -> voltages``.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import replace
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from mjnmpc.errors import ConfigError, MjnmpcError, unknown_key
from mjnmpc.robot.catalog import bundled_robots
from mjnmpc.scenario.load import bundled_scenarios
from mjnmpc.scenario.load import load_scenario as _load_file
from mjnmpc.scenario.model import Scenario
from mjnmpc.scenario.overrides import apply_overrides
from mjnmpc.scenario.parse import parse_scenario

__all__ = [
    "Fields",
    "Log",
    "Metrics",
    "Run",
    "bundled_robots",
    "bundled_scenarios",
    "load_scenario",
    "override",
    "run",
]

Overrides = Sequence[str] | Mapping[str, Any] | None
"""``["section.key=value", ...]`` (TOML values, as ``--set``) or ``{"section.key": value}``."""


# -- scenarios --------------------------------------------------------------------------------
def _remember(scenario: Scenario, base_dir: Path | None) -> Scenario:
    """``scenario`` knowing the folder its relative files resolve against (`Scenario.base_dir`)."""
    if scenario.base_dir is None and base_dir is not None:
        return replace(scenario, base_dir=Path(base_dir))
    return scenario


def _base_dir_of(scenario: Scenario) -> Path | None:
    return scenario.base_dir


MAX_DEPTH = 32  # nesting of an override's value: no scenario field is nested deeper than 4


def _toml(value: Any, key: str, depth: int = 0) -> str:
    """A Python value as TOML text, for `apply_overrides`."""
    if depth > MAX_DEPTH:
        raise ConfigError(key, "a value nested deeper", f"at most {MAX_DEPTH} levels of nesting")
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):  # TOML spells the non-finite ones nan, inf, -inf (rejected later)
        if math.isnan(value):
            return "nan"
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (str, PathLike)):
        # a TOML basic string: JSON's escapes are TOML's, but not its surrogate pairs
        return json.dumps(str(value), ensure_ascii=False)
    if isinstance(value, Mapping):
        return (
            "{"
            + ", ".join(
                f"{json.dumps(str(k), ensure_ascii=False)} = {_toml(v, f'{key}.{k}', depth + 1)}"
                for k, v in value.items()
            )
            + "}"
        )
    if isinstance(value, (list, tuple)):
        items = (_toml(v, f"{key}[{i}]", depth + 1) for i, v in enumerate(value))
        return "[" + ", ".join(items) + "]"
    raise ConfigError(
        key,
        value,
        "a number, string, boolean, list or table (TOML has no null: "
        "to drop a key, edit scenario.raw and use load_scenario)",
    )


def _override_items(overrides: Overrides) -> list[str]:
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, Mapping):
        items = []
        for key, value in overrides.items():
            if not isinstance(key, str) or not key:
                raise ConfigError("overrides", key, "field paths such as 'controller.R'")
            items.append(f"{key}={_toml(value, key)}")
        return items
    if not isinstance(overrides, Sequence):
        raise ConfigError(
            "overrides",
            overrides,
            "a list of 'section.key=value' strings or a {'section.key': value} dict",
        )
    for item in overrides:
        if not isinstance(item, str):
            raise ConfigError("overrides", item, "'section.key=value' strings (or pass a dict)")
    return list(overrides)


def load_scenario(
    source: str | PathLike | Mapping,
    overrides: Overrides = None,
    *,
    base_dir: str | PathLike | None = None,
) -> Scenario:
    """Read, override and validate a scenario.

    Args:
        source: A bundled scenario's name (see `bundled_scenarios`), the path of a ``.toml``
            file, a dictionary with the same content as a scenario file, or a `Scenario`
            (then this is `override`).
        overrides: Changes applied before validation: ``["duration=10", "controller.R=0"]``
            (TOML values, as the CLI's ``--set``) or ``{"duration": 10, "controller.R": 0}``.
        base_dir: For a dictionary only: the folder its relative files (meshes, an MJCF robot)
            are relative to (default: the working directory). A file's are relative to the file.

    Returns:
        The validated, frozen `mjnmpc.scenario.model.Scenario`.

    Raises:
        ConfigError: Naming the first bad field, the value and what is allowed, in one line.

    Example:
        >>> sc = load_scenario("free", {"duration": 5})
        >>> sc.name, sc.duration
        ('free', 5.0)
    """
    items = _override_items(overrides)
    if base_dir is not None and not isinstance(base_dir, (str, PathLike)):
        raise ConfigError("base_dir", base_dir, "a folder path (str or os.PathLike) or None")
    if isinstance(source, Mapping):
        folder = Path(base_dir) if base_dir is not None else None
        try:  # a deep copy: the caller's dict stays theirs
            data = apply_overrides(dict(source), items)
            return _remember(parse_scenario(data, base_dir=folder), folder)
        except RecursionError:
            raise ConfigError(
                "scenario", "a dict nested too deep", "a scenario table (at most 4 levels deep)"
            ) from None
    if isinstance(source, Scenario):
        return override(source, items, base_dir=base_dir)
    if not isinstance(source, (str, PathLike)):
        raise ConfigError(
            "scenario", type(source).__name__, "a bundled name, a path to a .toml file or a dict"
        )
    if base_dir is not None:
        raise ConfigError(
            "base_dir",
            str(base_dir),
            "not set for a file (its relative paths are relative to the file's folder)",
        )
    scenario = _load_file(source if isinstance(source, str) else Path(source), items)
    bundled = bundled_scenarios()
    path = bundled[source] if isinstance(source, str) and source in bundled else Path(source)
    return _remember(scenario, path.parent)  # the folder `mjnmpc.scenario.load.load_scenario` used


def override(
    scenario: Scenario, overrides: Overrides, *, base_dir: str | PathLike | None = None
) -> Scenario:
    """A new scenario: ``scenario.raw`` with ``overrides`` applied, validated again.

    Args:
        scenario: A validated scenario (it is not changed: scenarios are frozen).
        overrides: As for `load_scenario`; applied after the ones ``scenario`` already has.
        base_dir: The folder relative files resolve against; default the one ``scenario`` was
            loaded with by `load_scenario` (else the working directory).

    Returns:
        The new `mjnmpc.scenario.model.Scenario`.

    Example:
        >>> sc = load_scenario("paper-workspace")
        >>> override(sc, {"controller.R": 0.0}).controller["R"], sc.controller["R"]
        (0.0, 0.8)
    """
    if not isinstance(scenario, Scenario):
        raise ConfigError("scenario", type(scenario).__name__, "a Scenario (from load_scenario)")
    if base_dir is not None and not isinstance(base_dir, (str, PathLike)):
        raise ConfigError("base_dir", base_dir, "a folder path (str or os.PathLike) or None")
    folder = Path(base_dir) if base_dir is not None else _base_dir_of(scenario)
    data = apply_overrides(scenario.raw, _override_items(overrides))
    return _remember(parse_scenario(data, default_name=scenario.name, base_dir=folder), folder)


def _path(value: Any, field: str) -> Path:
    """``value`` as a `Path`, or one `ConfigError` (None, a number, ...)."""
    if not isinstance(value, (str, PathLike)) or not str(value):
        raise ConfigError(field, value, "a path (a non-empty str or os.PathLike)")
    return Path(value)


# -- results ----------------------------------------------------------------------------------
class Fields(Mapping):
    """A read-only record with attribute access: ``fields.key`` is ``fields["key"]``.

    Nested tables are `Fields` too; arrays come back read-only. `to_dict` returns a plain,
    independent copy (for ``json.dump`` or ``np.savez``).
    """

    __slots__ = ("_data",)

    def __init__(self, data: Mapping) -> None:
        object.__setattr__(self, "_data", dict(data))

    def __getitem__(self, key: str) -> Any:
        value = self._data[key]
        if isinstance(value, Mapping):
            return Fields(value)
        if isinstance(value, np.ndarray):
            value = value.view()
            value.flags.writeable = False
        return value

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            return self[name]
        except KeyError:
            raise AttributeError(
                f"{type(self).__name__} has no field {name!r}; fields: {', '.join(self._data)}"
            ) from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is read-only (use to_dict() for a copy)")

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | {k for k in self._data if k.isidentifier()})

    def __reduce__(self):
        return type(self), (self._data,)

    def __repr__(self) -> str:
        def short(v):
            if isinstance(v, np.ndarray):
                return f"array{v.shape}"
            if isinstance(v, float):
                return f"{v:.6g}"
            if isinstance(v, Mapping):
                return "{" + ", ".join(f"{k}: {short(x)}" for k, x in v.items()) + "}"
            return repr(v)

        return (
            f"{type(self).__name__}({', '.join(f'{k}={short(v)}' for k, v in self._data.items())})"
        )

    def to_dict(self) -> dict:
        """A plain ``dict`` copy (nested tables and arrays copied too)."""
        return copy.deepcopy(self._data)


class Metrics(Fields):
    """A run's ``metrics.json`` as an object: ``run.metrics.rms_tracking_error_m``.

    Keys (the README lists them with their definitions): ``scenario``, ``controller``,
    ``status``, ``rms_tracking_error_m``, ``max_tracking_error_m``, ``rms_tracking_error_away_m``
    and ``_near_m`` (while every link is farther / closer than 0.2 m from every obstacle) [m],
    ``min_clearance_m`` [m] (None without obstacles) and ``min_clearance_time_s`` (the first physics step at it [s]), ``collisions`` (physics steps with signed
    distance <= 0) and ``contact_time_s`` (their time [s]), ``solve_time_ms`` (``median``, ``p95``, ``max``) [ms], ``solver_failures``,
    ``invalid_commands``, ``samples``, ``mujoco_warnings``, ``sim_time_s`` [s], ``wall_time_s``
    [s], ``realtime_factor``, ``wall_time_split_s`` (``solver``, ``controller_glue``,
    ``mujoco``, ``loop_glue``) [s].
    """

    __slots__ = ()


class Log(Fields):
    """A run's ``log.npz`` as an object: ``run.log.q`` is the (samples, nq) joint angles [rad].

    Per control sample: ``t`` [s], ``q`` [rad], ``qd`` [rad/s], ``voltages`` [V] (joint order),
    ``ee``, ``ref`` [m] (tool and desired point), ``clearance`` [m], ``solve_time`` [s],
    ``iterations``, ``success``, ``fallback``, ``Q``, ``R`` (per prediction step), ``capsules``
    (samples x K x 2 x 3 [m]); every 10 ms: ``t_fine``, ``q_fine``, ``ee_fine``, ``ref_fine``,
    ``clearance_fine``; and the scene: ``obstacle_centres``, ``obstacle_radii``,
    ``obstacle_velocities``, ``cover_centres``, ``cover_radii``, ``waypoints``, ``closed``,
    ``period``, ``robot``, ``joint_names``, ``capsule_radii``.
    """

    __slots__ = ()


class Run:
    """One finished closed-loop run: what `run` returns.

    Attributes:
        scenario: The `mjnmpc.scenario.model.Scenario` that ran.
        metrics: `Metrics`, the content of ``metrics.json``.
        log: `Log`, the arrays of ``log.npz``.
        result: The `mjnmpc.sim.loop.RunResult` underneath (for `mjnmpc.sim.loop.write_outputs`).
        out_dir: Where `write` last wrote the run (None before).
    """

    def __init__(self, scenario: Scenario, result: Any) -> None:
        self.scenario = scenario
        self.result = result
        self.metrics = Metrics(result.metrics)
        self.log = Log(result.log)
        self.out_dir: Path | None = None
        self._tmp: tempfile.TemporaryDirectory | None = None

    @property
    def status(self) -> str:
        """``completed``, ``interrupted`` (Ctrl-C or SIGTERM: the log so far) or ``failed``
        (the solver failure rate passed 50 %)."""
        return self.result.status

    def __repr__(self) -> str:
        m = self.metrics
        return (
            f"Run(scenario={m.scenario!r}, controller={m.controller!r}, status={self.status!r}, "
            f"rms_tracking_error_m={m.rms_tracking_error_m:.4g}, collisions={m.collisions})"
        )

    def write(self, out_dir: str | PathLike, overwrite: bool = False) -> Path:
        """Write ``metrics.json``, ``log.npz`` and ``plant.mjb.gz`` into ``out_dir``, as
        ``mjnmpc run --out`` does (each file atomically).

        Args:
            out_dir: A new or empty folder (created with its parents).
            overwrite: Allow a folder that already holds files (ours are replaced).

        Returns:
            ``out_dir``, also kept as `out_dir` for `plot` and `render`.
        """
        from mjnmpc.runlog.write import prepare_out_dir, write_outputs

        out = _path(out_dir, "out_dir")
        if not isinstance(overwrite, (bool, np.bool_)):
            raise ConfigError("overwrite", overwrite, "True or False")
        # new or empty unless overwrite, a directory (not below a file), writable (a probe
        # file), as `mjnmpc run --out` checks
        prepare_out_dir(out, bool(overwrite), field="out_dir", hint="overwrite=True")
        write_outputs(self.result, out)
        self.out_dir = out
        return out

    def _log_dir(self) -> Path:
        """Where the plotter and the renderer read the run: `out_dir`, else a private temp dir."""
        if self.out_dir is not None:
            return self.out_dir
        if self._tmp is None:
            from mjnmpc.runlog.write import write_outputs

            self._tmp = tempfile.TemporaryDirectory(prefix="mjnmpc-run-")
            write_outputs(self.result, self._tmp.name)
        return Path(self._tmp.name)

    def plot(self, out_dir: str | PathLike | None = None) -> list[Path]:
        """The paper's figures as PNGs (`mjnmpc.viz.plot.plot_log`, as ``mjnmpc plot``).

        Args:
            out_dir: Where to write them; default next to the log, in `out_dir` (then `write`
                must have been called).

        Returns:
            The paths of the figures.
        """
        from mjnmpc.runlog.write import check_writable
        from mjnmpc.viz.plot import plot_log

        if out_dir is not None:
            out_dir = check_writable(_path(out_dir, "out_dir"), "out_dir")  # not a file
        if out_dir is None:
            if self.out_dir is None:
                raise ConfigError(
                    "out_dir",
                    None,
                    "a folder for the figures (or write() the run "
                    "first: they then go next to its log)",
                )
            return plot_log(self.out_dir)
        return plot_log(self._log_dir(), out_dir)

    def render(self, video_path: str | PathLike | None = None, **video_options: Any) -> Path:
        """An MP4 of the run, replayed in the plant's own model (`mjnmpc.viz.render.render_log`).

        Needs an offscreen OpenGL backend (EGL or OSMesa); without one, `RenderError` in one line.

        Args:
            video_path: The file to write (replaced if it exists); default ``video.mp4`` in
                `out_dir` (then `write` must have been called).
            **video_options: The keyword options of `mjnmpc.viz.render.render_log` (as ``mjnmpc
                render``'s): ``speed`` (playback speed, 1 = real time), ``width``, ``height``
                [px] (even), ``fps``, ``progress`` (a callable ``(frame, n_frames)``), ...

        Returns:
            The video's path.
        """
        import inspect

        from mjnmpc.viz.render import render_log

        allowed = [
            p.name
            for p in inspect.signature(render_log).parameters.values()
            if p.kind is p.KEYWORD_ONLY
        ]
        for key in video_options:
            if key not in allowed:
                raise unknown_key("render", key, allowed)
        if video_path is not None:
            video_path = _path(video_path, "video_path")
        if video_path is None:
            if self.out_dir is None:
                raise ConfigError(
                    "video_path",
                    None,
                    "an .mp4 path (or write() the run first: the video then goes next to its log)",
                )
            return render_log(self.out_dir, **video_options)
        return render_log(self._log_dir(), video_path, **video_options)


# -- running ----------------------------------------------------------------------------------
def _controller(controller: Any, scenario: Scenario) -> tuple[Scenario, Any, str | None]:
    """The scenario to run, the controller instance (None: the scenario's kind) and its label
    for the metrics (None: the scenario's kind names it), checked by the plug-in registry."""
    from mjnmpc.control.registry import check_controller

    if controller is None:
        return scenario, None, None
    if isinstance(controller, str):
        if controller != scenario.controller.get("kind"):
            scenario = override(scenario, [f"controller.kind={json.dumps(controller)}"])
        return scenario, None, None
    if isinstance(controller, type):
        settings = {k: v for k, v in scenario.controller.items() if k != "kind"}
        label = controller.__name__
        try:
            instance = controller(settings)
        except (MjnmpcError, KeyboardInterrupt):
            raise
        except BaseException as exc:  # SystemExit too: a plug-in must not end the caller
            raise ConfigError(
                "controller", label, f"a class constructible from the settings ({exc})"
            ) from None
        return scenario, check_controller(instance, label, "controller"), label
    label = type(controller).__name__
    return scenario, check_controller(controller, label, "controller"), label


def _observers(progress: Any, observers: Any) -> list:
    if progress is not None and not callable(progress):
        raise ConfigError("progress", progress, "None or a callable (t, duration)")
    if isinstance(observers, (str, bytes)) or not isinstance(observers, Sequence):
        raise ConfigError("observers", observers, "a list of mjnmpc.sim.loop.Observer")
    for o in observers:
        if not all(callable(getattr(o, m, None)) for m in ("start", "sample", "stop")):
            raise ConfigError("observers", o, "objects with start(), sample() and stop()")
    return list(observers)


def _viewer(viewer: Any, viewer_speed: Any) -> list:
    """The live viewer's observer (`mjnmpc.viz.viewer`), or none."""
    if not isinstance(viewer, (bool, np.bool_)):
        raise ConfigError("viewer", viewer, "True or False")
    if not viewer:
        return []
    from mjnmpc.viz.viewer import LiveViewer

    return [LiveViewer(speed=viewer_speed)]


def run(
    scenario: Scenario | str | PathLike | Mapping,
    controller: Any = None,
    *,
    progress: Callable[[float, float], None] | None = None,
    observers: Sequence[Any] = (),
    viewer: bool = False,
    viewer_speed: float = 1.0,
) -> Run:
    """Run a scenario in closed loop (`mjnmpc.sim.loop.simulate`), as ``mjnmpc run`` does.

    Args:
        scenario: A `mjnmpc.scenario.model.Scenario`, or anything `load_scenario` takes.
        controller: None for the scenario's ``controller.kind``; a name (``"fixed"``,
            ``"fuzzy"``, an entry point, ``"package.module:Class"``: the scenario with
            ``controller.kind`` set to it, as ``--controller``); a controller class (built
            with the scenario's ``[controller]`` settings); or an instance with ``period`` [s],
            ``reset(task)`` and ``compute(measurement) -> voltages [V]``.
        progress: Optional callable ``(t, duration)`` [s], called after every sample.
        observers: `mjnmpc.sim.loop.Observer`s, told when the loop starts, after each
            sample and when it stops.
        viewer: Watch the run live in MuJoCo's viewer (`mjnmpc.viz.viewer.LiveViewer`; needs a
            display: without one, a `RenderError` before the run starts).
        viewer_speed: The viewer's playback speed (1 = real time: the run is slowed to it).

    Returns:
        The `Run`. Collisions do not raise: they are counted in ``run.metrics.collisions``;
        Ctrl-C or SIGTERM end the run early with ``run.status == "interrupted"`` and the log
        so far.

    Raises:
        ConfigError: A bad scenario field, controller or argument, in one line.
        ControllerError: The controller's ``reset()`` raised, or ``compute()`` raised
            `SystemExit`; ``exc.run`` is the `Run` up to it (None before the first sample).
        RunInterrupted: Ctrl-C or SIGTERM before the first sample was complete.
        RenderError: ``viewer=True`` without a display.

    Example:
        >>> r = run(load_scenario("free", {"duration": 2}))
        >>> r.status, r.metrics.samples
        ('completed', 4)
    """
    from mjnmpc.errors import ControllerError
    from mjnmpc.sim.loop import simulate

    watchers = _observers(progress, observers)
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    scenario, instance, label = _controller(controller, scenario)
    watchers += _viewer(viewer, viewer_speed)
    try:
        result = simulate(scenario, instance, progress=progress, observers=watchers)
    except ControllerError as exc:
        if exc.result is not None:
            _label(exc.result, label)
            exc.run = Run(scenario, exc.result)
        raise
    return Run(scenario, _label(result, label))


def _label(result: Any, label: str | None) -> Any:
    if label is not None:  # the scenario's controller.kind did not make this controller
        result.metrics["controller"] = label
    return result
