"""The scenario layer: TOML files validated by a declared schema (`mjnmpc.scenario.schema`),
then checked against the robot (`mjnmpc.scenario.parse`) into a frozen `Scenario`
(`mjnmpc.scenario.model`); reading files (`mjnmpc.scenario.load`), ``--set`` overrides
(`mjnmpc.scenario.overrides`) and the warnings about a scenario that is valid but probably not
meant (`mjnmpc.scenario.warnings`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mjnmpc._lazy import lazy_exports

_NAMES = {
    "Scenario": "mjnmpc.scenario.model",
    "ScenarioWarning": "mjnmpc.scenario.warnings",
    "ToolCapacity": "mjnmpc.scenario.warnings",
    "path_warnings": "mjnmpc.scenario.warnings",
    "tool_capacity": "mjnmpc.scenario.warnings",
    "load_scenario": "mjnmpc.scenario.load",
    "bundled_scenarios": "mjnmpc.scenario.load",
    "read_scenario_file": "mjnmpc.scenario.load",
    "parse_scenario": "mjnmpc.scenario.parse",
    "apply_overrides": "mjnmpc.scenario.overrides",
    "ScenarioFile": "mjnmpc.scenario.schema",
    "validate_scenario": "mjnmpc.scenario.schema",
    "scenario_json_schema": "mjnmpc.scenario.schema",
    "PATH_KINDS": "mjnmpc.scenario.schema",
    "ROBOT_NAMES": "mjnmpc.scenario.schema",
}
__all__ = [
    "PATH_KINDS",
    "ROBOT_NAMES",
    "Scenario",
    "ScenarioFile",
    "ScenarioWarning",
    "ToolCapacity",
    "apply_overrides",
    "bundled_scenarios",
    "load_scenario",
    "parse_scenario",
    "path_warnings",
    "read_scenario_file",
    "scenario_json_schema",
    "tool_capacity",
    "validate_scenario",
]
__getattr__, __dir__ = lazy_exports(__name__, _NAMES)

if TYPE_CHECKING:
    from mjnmpc.scenario.load import bundled_scenarios, load_scenario, read_scenario_file
    from mjnmpc.scenario.model import Scenario
    from mjnmpc.scenario.overrides import apply_overrides
    from mjnmpc.scenario.parse import parse_scenario
    from mjnmpc.scenario.schema import (
        PATH_KINDS,
        ROBOT_NAMES,
        ScenarioFile,
        scenario_json_schema,
        validate_scenario,
    )
    from mjnmpc.scenario.warnings import ScenarioWarning, ToolCapacity, path_warnings, tool_capacity
