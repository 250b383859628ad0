"""The scpg app from Python: run a scenario into a run folder, as ``scpg run`` does.

The scenario is loaded, checked and run by the same Rust functions as the CLI (``_scpg.app``,
``python/src/app.rs``): the same messages, files and bits. This module only shapes the
arguments and reads the run folder back.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ._scpg import app as _app

ScenarioError = _app.ScenarioError
RunError = _app.RunError

#: The scenario ``scpg run`` runs without an argument (and ``run_scenario(None)``).
DEFAULT_SCENARIO: str = _app.DEFAULT_SCENARIO

__all__ = [
    "DEFAULT_SCENARIO",
    "RunError",
    "RunResult",
    "ScenarioError",
    "list_scenarios",
    "resolve_scenario",
    "run_scenario",
]


def list_scenarios(descriptions: bool = False) -> list[str] | dict[str, str]:
    """The built-in scenarios, in ``scpg list``'s order.

    Returns their names, or with ``descriptions=True`` a dict name -> one-line description.
    """
    rows = _app.list_scenarios()
    if descriptions:
        return {name: d for name, d, _ in rows}
    return [name for name, _, _ in rows]


def _scenario_arg(path_or_dict: Any) -> str | dict | None:
    if path_or_dict is None or isinstance(path_or_dict, str):
        return path_or_dict
    if isinstance(path_or_dict, os.PathLike):
        p = os.fspath(path_or_dict)
        return p if isinstance(p, str) else os.fsdecode(p)
    if isinstance(path_or_dict, Mapping):
        return _plain(path_or_dict)
    raise TypeError(
        "a scenario is a built-in name or a path (str or os.PathLike) or a dict, "
        f"not {type(path_or_dict).__name__}"
    )


def _plain(d: Mapping) -> dict:
    """A Mapping (and the Mappings inside it) as plain dicts, for the Rust side."""
    return {k: _plain(v) if isinstance(v, Mapping) else v for k, v in d.items()}


def _overrides_arg(overrides: Mapping | None) -> dict | None:
    if overrides is None:
        return None
    if not isinstance(overrides, Mapping):
        raise TypeError(
            "overrides is a dict of dotted keys to values, e.g. "
            '{"cpg.neurons_per_ensemble": 100}, '
            f"not {type(overrides).__name__}"
        )
    return _plain(overrides)


def resolve_scenario(path_or_dict: Any = None, overrides: Mapping | None = None) -> str:
    """The scenario with every default filled in, as TOML (what ``scpg validate --verbose``
    prints, and what a run writes as ``scenario.toml``). Raises ``ScenarioError`` as
    :func:`run_scenario` does; runs nothing."""
    _, _, text = _app.resolve(_scenario_arg(path_or_dict), _overrides_arg(overrides))
    return text


def run_scenario(
    path_or_dict: Any = None,
    overrides: Mapping | None = None,
    out: str | os.PathLike | None = None,
    progress: bool = False,
) -> RunResult:
    """Run a scenario into a run folder, as ``scpg run`` does, and return what it wrote.

    ``path_or_dict``: a built-in scenario name (see :func:`list_scenarios`), a path to a TOML
    scenario file (an existing file wins over a name, as in the CLI), or a dict in the TOML
    structure (``{"duration_s": 5, "cpg": {"model": "spiking"}}``; named ``dict`` in messages,
    and its run ``dict`` unless it has a ``name``); ``None``: the CLI's default scenario.

    ``overrides``: dotted keys to values, ``{"cpg.neurons_per_ensemble": 100}``, applied in
    order like ``scpg run --set KEY=VALUE`` (each value is written as a TOML literal and read by
    the CLI's parser, so ``2`` is an integer and ``2.0`` a float, as on the command line).

    ``out``: the run folder, new or empty (as ``--out``); ``None``: a new folder
    ``scpg-runs/<name>-<UTC timestamp>`` in the system's temporary folder, which is kept (its
    path is ``result.dir``).

    ``progress``: show a progress line on ``sys.stderr``.

    Raises ``ScenarioError`` (a ``ValueError``) with the CLI's message for a scenario that
    cannot run, ``FileExistsError`` for an ``out`` that is not new or empty, ``RunError`` (a
    ``RuntimeError``) with the stop reason for a run that did not finish. Ctrl-C stops the run
    after its current step, writes what was recorded (``summary.json``: ``complete: false``,
    ``stop_reason: "interrupted"``) and then raises ``KeyboardInterrupt``. Those exceptions
    from a run carry ``run_dir`` and ``result`` (a :class:`RunResult` of the partial record).
    """
    scenario = _scenario_arg(path_or_dict)
    ov = _overrides_arg(overrides)
    out_arg = None if out is None else os.fspath(out)
    if isinstance(out_arg, bytes):
        out_arg = os.fsdecode(out_arg)
    try:
        run_dir = _app.run(scenario, ov, out_arg, bool(progress))
    except BaseException as e:
        run_dir = getattr(e, "run_dir", None)
        if run_dir is not None:
            try:
                e.result = RunResult(run_dir)
            except Exception:  # the folder is what it is; the exception is what matters
                pass
            if hasattr(e, "add_note"):
                e.add_note(f"scpg: the run folder {run_dir} holds what was recorded")
        raise
    return RunResult(run_dir)


class RunResult:
    """A run folder, read back: ``summary`` (the dict of ``summary.json``), ``timeseries``
    (column name -> 1-D float64 array, from ``timeseries.npz``), ``dir``, ``complete``,
    ``stop_reason``. ``RunResult(path)`` opens any run folder, the CLI's too."""

    def __init__(self, dir: str | os.PathLike):
        self.dir = Path(dir)
        with open(self.dir / "summary.json", encoding="utf-8") as f:
            #: The run's ``summary.json`` as a dict (the same keys, the same numbers).
            self.summary: dict[str, Any] = json.load(f)

    @property
    def complete(self) -> bool:
        """True only when the loop, every sub-run and every file of the run are complete."""
        return bool(self.summary.get("complete"))

    @property
    def stop_reason(self) -> str:
        """``finished``, ``interrupted``, ``running`` or ``error: ...`` (docs/scenarios.md)."""
        return self.summary.get("stop_reason", "")

    @property
    def files(self) -> list[Path]:
        """The files of the run folder that are whole (the summary's ``files``)."""
        return [self.dir / f for f in self.summary.get("files", [])]

    @cached_property
    def _npz(self) -> dict[str, np.ndarray]:
        path = self.dir / "timeseries.npz"
        if not path.is_file():
            return {}
        with np.load(path) as z:
            return {k: z[k] for k in z.files}

    @cached_property
    def timeseries(self) -> dict[str, np.ndarray]:
        """Column name -> 1-D float64 array, the columns of ``timeseries.csv`` / ``.npz`` in
        their order (``t_s``, the drives, ``psi_<j>_rad``, ``x_hat_<i>``, ...; docs/scenarios.md);
        empty when the run wrote no time series."""
        z = self._npz
        return {k: v for k, v in z.items() if k not in ("shape", "shape_t_s")}

    @property
    def shape(self) -> np.ndarray | None:
        """The robot's shape (samples x segments x [x m, y m, yaw rad]), or None without a body."""
        return self._npz.get("shape")

    @property
    def shape_t_s(self) -> np.ndarray | None:
        """Times of :attr:`shape` (s), or None without a body."""
        return self._npz.get("shape_t_s")

    def __repr__(self) -> str:
        s = self.summary

        def num(key: str) -> str:
            v = s.get(key)
            return "n/a" if v is None else f"{v:.3f}"

        return (
            f"RunResult({s.get('scenario')!r}, complete={self.complete}, "
            f"stop_reason={self.stop_reason!r}, simulated_s={s.get('simulated_s')}, "
            f"forward_speed_mps={num('forward_speed_mps')}, "
            f"frequency_hz={num('frequency_hz')}, dir={str(self.dir)!r})"
        )
