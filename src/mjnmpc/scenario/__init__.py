"""The scenario layer: TOML files validated by a declared schema (`mjnmpc.scenario.schema`),
then checked against the robot (`mjnmpc.scenario.parse`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "Scenario": "mjnmpc.scenario.parse",
    "ScenarioWarning": "mjnmpc.scenario.parse",
    "ToolCapacity": "mjnmpc.scenario.parse",
    "load_scenario": "mjnmpc.scenario.parse",
    "bundled_scenarios": "mjnmpc.scenario.parse",
    "parse_scenario": "mjnmpc.scenario.parse",
    "apply_overrides": "mjnmpc.scenario.parse",
    "path_warnings": "mjnmpc.scenario.parse",
    "tool_capacity": "mjnmpc.scenario.parse",
    "ScenarioFile": "mjnmpc.scenario.schema",
    "SweepFile": "mjnmpc.scenario.schema",
    "validate_scenario": "mjnmpc.scenario.schema",
    "validate_sweep": "mjnmpc.scenario.schema",
    "scenario_json_schema": "mjnmpc.scenario.schema",
    "sweep_json_schema": "mjnmpc.scenario.schema",
    "PATH_KINDS": "mjnmpc.scenario.schema",
    "ROBOT_NAMES": "mjnmpc.scenario.schema",
}
__all__ = [
    "PATH_KINDS",
    "ROBOT_NAMES",
    "Scenario",
    "ScenarioFile",
    "ScenarioWarning",
    "SweepFile",
    "ToolCapacity",
    "apply_overrides",
    "bundled_scenarios",
    "load_scenario",
    "parse_scenario",
    "path_warnings",
    "scenario_json_schema",
    "sweep_json_schema",
    "tool_capacity",
    "validate_scenario",
    "validate_sweep",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.scenario.parse import (
        Scenario,
        ScenarioWarning,
        ToolCapacity,
        apply_overrides,
        bundled_scenarios,
        load_scenario,
        parse_scenario,
        path_warnings,
        tool_capacity,
    )
    from mjnmpc.scenario.schema import (
        PATH_KINDS,
        ROBOT_NAMES,
        ScenarioFile,
        SweepFile,
        scenario_json_schema,
        sweep_json_schema,
        validate_scenario,
        validate_sweep,
    )
