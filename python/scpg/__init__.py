"""scpg: spiking central pattern generators on a fast Rust NEF core, from Python."""

from ._scpg import __version__
from .app import (
    DEFAULT_SCENARIO,
    RunError,
    RunResult,
    ScenarioError,
    list_scenarios,
    resolve_scenario,
    run_scenario,
)

__all__ = [
    "__version__",
    "DEFAULT_SCENARIO",
    "RunError",
    "RunResult",
    "ScenarioError",
    "list_scenarios",
    "resolve_scenario",
    "run_scenario",
]
