"""A sweep spec: its declared schema (`SweepFile`, in the vocabulary of `mjnmpc.fields`), the
validated `SweepSpec`, and its runs (`expand`: draw x grid point x setting, each with a stable
id and a `run_key`), checked up front by `check_sweep`."""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import sys
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import ConfigDict, Discriminator, Field, Tag, model_validator

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from mjnmpc.errors import ConfigError, MjnmpcError, UnknownKeyError
from mjnmpc.fields import (
    INTEGRAL,
    MAX_NAME,
    MAX_TEXT,
    NAME_EXPECTED,
    Bool,
    F,
    FileName,
    Int,
    Name,
    Number,
    Str,
    Table,
    Text,
    fail,
    json_schema,
    validate,
)
from mjnmpc.scenario.schema import MAX_JOINTS

__all__ = [
    "SweepFile",
    "SweepSpec",
    "bundled_sweeps",
    "check_sweep",
    "expand",
    "load_sweep",
    "run_key",
    "scenario_source",
    "sweep_json_schema",
    "validate_sweep",
]


MAX_RUNS = 100_000  # runs of a sweep: draws x grid points x settings (the draws' own bound)


MAX_LIST = 1000  # grid values, settings, overrides, random fields of a sweep


# -- sweep spec -----------------------------------------------------------------------------------
NumberOrList = Number | Annotated[list[Number], Field(max_length=MAX_JOINTS)]


_DISTS = "{ uniform = [lo, hi] }, { choice = [...] } or { normal = [mean, sd] }"


def _same_shape(pair: list, field: str) -> None:
    a, b = pair
    if isinstance(a, list) != isinstance(b, list) or (isinstance(a, list) and len(a) != len(b)):
        raise fail(field, list(pair), "[a, b]: two numbers or two lists of equal length")


def _pairs(pair: list) -> list[tuple[float, float]]:
    """[a, b] of numbers or of equal-length lists as the pairs (a_i, b_i)."""
    a, b = pair
    return list(zip(a, b)) if isinstance(a, list) else [(a, b)]


class Uniform(Table):
    """``{ uniform = [lo, hi] }``: lo <= hi (each entry of lists)."""

    uniform: Annotated[list[NumberOrList], Field(min_length=2, max_length=2)] = F(
        ..., "[lo, hi]: numbers or equal-length lists, lo <= hi"
    )

    @model_validator(mode="after")
    def _shape(self) -> Uniform:
        _same_shape(self.uniform, "uniform")
        if any(lo > hi for lo, hi in _pairs(self.uniform)):
            raise fail("uniform", list(self.uniform), "[lo, hi] with lo <= hi (each entry)")
        return self


class Normal(Table):
    """``{ normal = [mean, sd] }``: sd >= 0 (each entry of lists)."""

    normal: Annotated[list[NumberOrList], Field(min_length=2, max_length=2)] = F(
        ..., "[mean, sd]: numbers or equal-length lists, sd >= 0"
    )

    @model_validator(mode="after")
    def _shape(self) -> Normal:
        _same_shape(self.normal, "normal")
        if any(sd < 0 for _, sd in _pairs(self.normal)):
            raise fail("normal", list(self.normal), "[mean, sd] with sd >= 0 (each entry)")
        return self


class Choice(Table):
    choice: Annotated[list[Any], Field(min_length=1, max_length=MAX_LIST)] = F(
        ..., f"a list of 1 to {MAX_LIST} values"
    )


def _dist_tag(v):
    if isinstance(v, dict) and len(v) == 1 and next(iter(v)) in ("uniform", "normal", "choice"):
        return next(iter(v))
    return None


Distribution = Annotated[
    Annotated[Uniform, Tag("uniform")]
    | Annotated[Normal, Tag("normal")]
    | Annotated[Choice, Tag("choice")],
    Discriminator(
        _dist_tag,
        custom_error_type="config",
        custom_error_message="distribution",
        custom_error_context={"expected": _DISTS},
    ),
]


Values = Annotated[
    list[Any],
    Field(min_length=1, max_length=MAX_LIST, description=f"a list of 1 to {MAX_LIST} values"),
]


Override = Annotated[
    Str, Field(pattern=r"^\s*[^=\s][^=]*=", max_length=MAX_TEXT, description="'section.key=value'")
]


Overrides = Annotated[list[Override], Field(max_length=MAX_LIST)]


class Setting(Table):
    """``[[settings]]``: a labelled set of overrides."""

    label: Annotated[Str, Field(min_length=1, max_length=MAX_NAME, pattern=r"^[^\x00-\x1f]+$")] = F(
        ..., f"a string of 1 to {MAX_NAME} printable characters"
    )
    set: Overrides = F([], "a list of 'section.key=value' strings (TOML values)")


class SweepFile(Table):
    """A sweep spec (TOML): a base scenario x random draws x grid x settings."""

    model_config = ConfigDict(extra="forbid", title="mjnmpc sweep")

    name: Name = F("sweep", NAME_EXPECTED)
    description: Text = F("", f"a string of at most {MAX_TEXT} characters, no NUL")
    base: FileName = F(..., "a bundled scenario name or a .toml path (relative to this file)")
    seed: Annotated[Int, Field(ge=0), INTEGRAL] = F(0, "an integer >= 0")
    draws: Annotated[Int, Field(ge=0, le=100_000), INTEGRAL] = F(0, "an integer in [0, 100000]")
    set: Overrides = F([], "a list of 'section.key=value' strings, for every run")
    random: Annotated[dict[str, Distribution], Field(max_length=MAX_LIST)] = F(
        {}, f"a table of field = {_DISTS}"
    )
    grid: Annotated[dict[str, Values], Field(max_length=MAX_LIST)] = F(
        {}, "a table of field = [values...]"
    )
    settings: Annotated[list[Setting], Field(min_length=1, max_length=MAX_LIST)] = Field(
        default_factory=lambda: [Setting(label="base")],
        description="an array of tables {label, set} (default: one, 'base', with no overrides)",
    )
    keep_logs: Bool = F(
        False,
        "true or false: write each run's log.npz, metrics.json and plant.mjb.gz to OUT/runs/RUN/",
    )

    @model_validator(mode="after")
    def _consistent(self):
        if self.random and self.draws == 0:
            raise fail("draws", 0, "an integer >= 1 when [random] is given")
        seen = set()
        for i, s in enumerate(self.settings):
            if s.label in seen:
                raise fail(f"settings[{i}].label", s.label, "a label no other setting has")
            seen.add(s.label)
        runs = (
            max(self.draws, 1) * len(self.settings) * math.prod(len(v) for v in self.grid.values())
        )
        if runs > MAX_RUNS:
            raise fail(None, runs, f"at most {MAX_RUNS} runs (draws x grid points x settings)")
        return self


def validate_sweep(data: dict) -> SweepFile:
    """Validate a sweep spec dictionary against the schema; `ConfigError` (one line) if not."""
    return validate(SweepFile, data, "sweep")


def sweep_json_schema() -> dict:
    """The JSON Schema of a sweep spec (``mjnmpc schema --sweep``)."""
    return json_schema(SweepFile, "mjnmpc sweep")


class SweepSpec:
    """A validated sweep file (the schema is `SweepFile`).

    Attributes:
        name, description: Labels.
        base: The base scenario: a bundled name or a path (resolved against the spec's folder).
        seed: Seed of the random draws (made up front).
        draws: Number of random draws (0: none; [random] needs >= 1).
        common: Overrides for every run (the spec's ``set``).
        random: field -> ``{"uniform": [lo, hi]}``, ``{"choice": [...]}`` or ``{"normal": [mean, sd]}``.
        grid: field -> values (their cartesian product, for every draw).
        settings: ``[{"label", "set"}, ...]``: each run once per draw x grid point.
        keep_logs: Also write each run's log, metrics and plant to ``OUT/runs/RUN/``.
    """

    def __init__(self, data: dict, base_dir: Path) -> None:
        from mjnmpc.scenario.load import bundled_scenarios

        doc = validate_sweep(data)
        self.name = doc.name
        self.description = doc.description
        base = doc.base
        if base not in bundled_scenarios():
            p = Path(base)
            base = str(p if p.is_absolute() else base_dir / p)
        self.base = base
        self.seed = doc.seed
        self.draws = doc.draws
        self.common = list(doc.set)
        self.random = {f: d.model_dump() for f, d in doc.random.items()}
        self.grid = dict(doc.grid)
        self.settings = [s.model_dump() for s in doc.settings]
        self.keep_logs = doc.keep_logs


def bundled_sweeps() -> dict[str, Path]:
    """Names and paths of the sweep specs shipped with the package (``mjnmpc/sweeps``)."""
    from importlib import resources

    root = resources.files("mjnmpc.studies") / "sweeps"
    return {Path(str(p)).stem: Path(str(p)) for p in root.iterdir() if str(p).endswith(".toml")}


def load_sweep(path: str | Path | SweepSpec) -> SweepSpec:
    """Read a sweep file: a path, or the name of a bundled sweep (``mjnmpc/sweeps``); a
    `SweepSpec` is returned as it is."""
    if isinstance(path, SweepSpec):
        return path
    bundled = bundled_sweeps()
    p = bundled.get(str(path), Path(path))
    if not p.is_file():
        close = difflib.get_close_matches(str(path), sorted(bundled), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(
            "SPEC", str(path), f"a sweep .toml file or one of {sorted(bundled)}{hint}"
        )
    from mjnmpc.scenario.load import MAX_FILE_BYTES

    if p.stat().st_size > MAX_FILE_BYTES:
        raise ConfigError("SPEC", str(p), f"a TOML file of at most {MAX_FILE_BYTES >> 20} MB")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(
            "SPEC", str(p), f"a readable TOML file ({str(exc).splitlines()[0]})"
        ) from None
    return SweepSpec(data, p.parent)


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(round(float(v), 12))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    raise ConfigError("sweep value", v, "a number, string, boolean or list")


def _draw(rng, kind, arg):
    if kind == "uniform":
        lo, hi = np.asarray(arg[0], float), np.asarray(arg[1], float)
        v = lo + (hi - lo) * rng.random(lo.shape)
    elif kind == "normal":
        mu, sd = np.asarray(arg[0], float), np.asarray(arg[1], float)
        v = mu + sd * rng.standard_normal(mu.shape)
    else:
        v = arg[int(rng.integers(len(arg)))]
    return v.tolist() if isinstance(v, np.ndarray) else v


def expand(spec: SweepSpec) -> list[dict]:
    """Every run of the sweep: ``{"id", "draw", "grid", "setting", "params", "overrides"}``
    (``draw`` and ``grid`` the indices of its draw and grid point), in a fixed order."""
    rng = np.random.default_rng(spec.seed)
    draws = [
        {f: _draw(rng, *next(iter(d.items()))) for f, d in spec.random.items()}
        for _ in range(max(spec.draws, 1))
    ]
    keys = list(spec.grid)
    points = [dict(zip(keys, vals)) for vals in itertools.product(*(spec.grid[k] for k in keys))]
    runs = []
    for di, draw in enumerate(draws):
        for gi, point in enumerate(points):
            for si, setting in enumerate(spec.settings):
                params = {**draw, **point}
                over = (
                    list(spec.common)
                    + [f"{k}={_toml(v)}" for k, v in params.items()]
                    + list(setting.get("set", []))
                )
                runs.append(
                    {
                        "id": f"d{di:04d}-g{gi:02d}-s{si}",
                        "draw": di,
                        "grid": gi,
                        "setting": setting["label"],
                        "params": params,
                        "overrides": over,
                    }
                )
    return runs


def scenario_source(base: str) -> tuple[dict, Path]:
    """The base scenario's dictionary and path, read once (for every run's `run_key`)."""
    from mjnmpc.scenario.load import read_scenario_file

    return read_scenario_file(base)


def run_key(data: dict, path: Path, overrides: list[str]) -> str:
    """The identity of a run: a hash of its full resolved scenario (the base's data with the
    run's overrides applied, and the base file). A resumed sweep reuses a result only when its
    key is the same, so an edited spec (another ``set``, seed or grid) reruns what it changes."""
    from mjnmpc.scenario.overrides import apply_overrides

    try:
        resolved = apply_overrides(data, overrides)
    except MjnmpcError as exc:  # recorded as invalid by the run itself
        resolved = {"error": str(exc), "overrides": list(overrides)}
    text = json.dumps({"base": str(path), "scenario": resolved}, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def check_sweep(spec: SweepSpec, runs: list[dict] | None = None) -> None:
    """Refuse, before any run, a spec that cannot work (every run would be invalid): a base that
    is not a valid scenario, overrides in ``set`` or a setting's ``set`` that make it invalid,
    and grid or random fields the scenario does not have (a misspelled key). A draw's own values
    may still make single runs invalid (a start posture inside a drawn obstacle): those are
    results, recorded per run."""
    import warnings

    from mjnmpc.scenario.load import load_scenario

    runs = expand(spec) if runs is None else runs

    def load(overrides):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_scenario(spec.base, overrides)

    try:
        load([])
    except MjnmpcError as exc:
        raise ConfigError("base", spec.base, f"a valid scenario ({exc})") from None
    try:
        load(spec.common)
    except MjnmpcError as exc:
        raise ConfigError(
            "set", spec.common, f"overrides giving a valid scenario ({exc})"
        ) from None
    firsts: dict[str, dict] = {}
    for r in runs:
        firsts.setdefault(r["setting"], r)
    for i, setting in enumerate(spec.settings):
        try:
            load(list(spec.common) + list(setting.get("set", [])))
        except MjnmpcError as exc:
            raise ConfigError(
                f"settings[{i}].set",
                setting.get("set", []),
                f"overrides giving a valid scenario ({exc})",
            ) from None
        first = firsts.get(setting["label"])
        if first is None:
            continue
        try:
            load(first["overrides"])
        except ConfigError as exc:
            if not isinstance(exc, UnknownKeyError) and exc.field != "--set":
                continue  # this draw's values: a result of the sweep, not a spec error
            # the grid or random field that brought the unknown key (the first that names it)
            named = [
                (t, k)
                for t in ("grid", "random")
                for k in getattr(spec, t)
                if str(exc.value) in k.split(".") or str(exc.value) == k
            ]
            table, key = named[0] if named else ("grid/random", [*spec.grid, *spec.random])
            raise ConfigError(
                f'{table}."{key}"' if named else table,
                key if not named else exc.value,
                f"a field of the scenario ({exc})",
            ) from None
