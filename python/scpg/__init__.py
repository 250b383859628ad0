"""scpg: spiking central pattern generators on a fast Rust NEF core, from Python.

`scpg.Simulator` is a Nengo backend (a drop-in for `nengo.Simulator`); `scpg.run_scenario` runs
the app's scenarios. See python/README.md.
"""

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


def __getattr__(name):
    # Nengo is imported only when the backend is used, so the app functions work without it
    if name in ("Simulator", "UnsupportedError"):
        from . import simulator

        return getattr(simulator, name)
    raise AttributeError(f"module 'scpg' has no attribute {name!r}")


__all__ = [
    "__version__",
    "DEFAULT_SCENARIO",
    "RunError",
    "RunResult",
    "ScenarioError",
    "Simulator",
    "UnsupportedError",
    "list_scenarios",
    "resolve_scenario",
    "run_scenario",
]
