"""`scpg.Simulator`: a drop-in for `nengo.Simulator` (Nengo 4.1 frontend) on scpg's Rust core."""

import warnings
from collections.abc import Mapping

import numpy as np

import nengo
from nengo.builder.connection import BuiltConnection
from nengo.builder.ensemble import BuiltEnsemble
from nengo.exceptions import (
    BuildError,
    ReadonlyError,
    SimulationError,
    SimulatorClosed,
    ValidationError,
)
from nengo.utils.progress import Progress, ProgressTracker

from . import _scpg
from ._translate import UnsupportedError, translate

BACKENDS = ("cpu", "loihi", "spinnaker")


class _Data(Mapping):
    """`sim.data`: probe data (read-only arrays with Nengo's shapes), and the built parameters
    of ensembles (`BuiltEnsemble`) and connections (`BuiltConnection`)."""

    def __init__(self, sim):
        self._sim = sim
        self._params = {}
        self._cache = {}

    def _probe_array(self, probe):
        sim = self._sim
        i = sim._tr.probe_index[probe]
        key = (probe, sim._n_steps_seen)
        if key in self._cache:
            return self._cache[key]
        data = sim._probe_rows(i)
        idx = sim._tr.probe_slices[probe]
        if idx is not None:
            data = data[:, idx]
        if data.shape[0] == 0:
            data = np.zeros((0,) + data.shape[1:])
        data.setflags(write=False)
        self._cache = {k: v for k, v in self._cache.items() if k[0] is not probe}
        self._cache[key] = data
        return data

    def __getitem__(self, key):
        sim = self._sim
        if isinstance(key, nengo.Probe) and key in sim._tr.probe_index:
            return self._probe_array(key)
        if isinstance(key, nengo.Probe) and key in sim._tr.const_probes:
            weights = np.asarray(self[sim._tr.const_probes[key]].weights)
            n = len(sim.trange(sample_every=key.sample_every))
            data = np.broadcast_to(weights, (n,) + weights.shape).copy()
            data.setflags(write=False)
            return data
        if key in self._params:
            return self._params[key]
        if isinstance(key, nengo.Ensemble) and key in sim._tr.ens_index:
            self._params[key] = sim._built_ensemble(key)
            return self._params[key]
        if isinstance(key, nengo.Connection) and key in sim._tr.conn_index:
            self._params[key] = sim._built_connection(key)
            return self._params[key]
        if isinstance(key, nengo.ensemble.Neurons) and key.ensemble in sim._tr.ens_index:
            return None
        if isinstance(key, (nengo.Node, nengo.Network)):
            return None
        raise KeyError(key)

    def _keys(self):
        tr = self._sim._tr
        return (
            list(tr.probe_index) + list(tr.const_probes) + list(tr.ens_index) + list(tr.conn_index)
        )

    def __iter__(self):
        return iter(self._keys())

    def __len__(self):
        return len(self._keys())

    def __contains__(self, key):
        try:
            self[key]
        except KeyError:
            return False
        return True

    def reset(self):
        self._cache.clear()


class Simulator:
    """Runs a `nengo.Network` on scpg's Rust NEF core (`nef`), like `nengo.Simulator`.

    Parameters
    ----------
    network : nengo.Network
        The network to build and simulate.
    dt : float
        Time step in seconds.
    seed : int, optional
        Seed of the stochastic processes of the simulation (nodes with Processes). As in Nengo,
        ``network.seed + 1`` when not given; the built objects are seeded by the network's
        seeds, exactly as Nengo seeds them.
    progress_bar : bool or nengo.utils.progress.ProgressBar
        Progress of `run` / `run_steps` (Nengo's progress bars).
    threads : int, optional
        Worker threads of the simulation (None = all cores). The results are the same bits for
        every thread count.
    backend : str
        ``"cpu"`` (the reference simulator, `nef`), ``"loihi"`` (the Loihi model: nengo-loihi's
        discretisation, integer state) or ``"spinnaker"`` (the SpiNNaker model: S16.15 fixed
        point, host I/O every 10 ms), the chip models of scpg's `neuromorphic` crate.
    optimize : bool
        Accepted for compatibility with Nengo; `nef` always runs its own fused step.
    model : None
        Nengo's prebuilt `Model` cannot be used (scpg builds in Rust); must be None.
    """

    # nengo_loihi and nengo_ocl state which Nengo test-suite tests they do not support in
    # their setup files; ours is python/nengo-suite.cfg.

    def __init__(
        self,
        network,
        dt=0.001,
        seed=None,
        progress_bar=True,
        threads=None,
        backend="cpu",
        optimize=True,
        model=None,
    ):
        self.closed = True  # until built
        if model is not None:
            raise UnsupportedError(
                "Simulator", "model", model, "scpg builds the network itself; pass network"
            )
        if network is None:
            raise ValidationError("a network is required", attr="network", obj=self)
        if backend not in BACKENDS:
            raise ValidationError(
                f"backend {backend!r} is not one of {BACKENDS}", attr="backend", obj=self
            )
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise ValidationError(f"dt must be finite and > 0 s (got {dt})", attr="dt", obj=self)
        if threads is not None and (int(threads) != threads or threads < 1):
            raise ValidationError(f"threads must be >= 1 (got {threads})", attr="threads", obj=self)
        if seed is None:
            if network.seed is not None:
                seed = network.seed + 1
            else:
                seed = np.random.randint(np.iinfo(np.int32).max)
        self.seed = int(seed)
        self.network = network
        self.progress_bar = progress_bar
        self.optimize = optimize
        self.backend = backend
        self._dt = dt
        self._threads = threads
        self._tr = translate(network, dt, self.seed)
        try:
            self._sim = _scpg.NefSimulator(
                self._tr.desc,
                dt,
                self.seed & 0xFFFFFFFFFFFFFFFF,
                threads=threads,
                backend=backend,
                # Nengo's rc precision: 32 runs nef's float32 mode (the cpu backend)
                precision=int(nengo.rc.get("precision", "bits")),
            )
        except _scpg.BuildFailed as e:
            raise BuildError(str(e)) from None
        self.data = _Data(self)
        self._n_steps_seen = 0
        self.closed = False

    # --------------------------------------------------------------------- Nengo's API
    def __enter__(self):
        if self.closed:
            raise SimulatorClosed("Cannot re-open after simulator is closed")
        return self

    def __exit__(self, exc_type, exc_value, traceback):
        self.close()

    def __del__(self):
        if not getattr(self, "closed", True):
            warnings.warn(
                "Simulator was deallocated while open. Please close simulators manually to "
                "ensure resources are properly freed.",
                ResourceWarning,
            )

    @property
    def dt(self):
        """Time step in seconds."""
        return self._dt

    @dt.setter
    def dt(self, dummy):
        raise ReadonlyError(attr="dt", obj=self)

    @property
    def n_steps(self):
        """Steps run since the build or the last reset."""
        return self._sim.n_steps

    @property
    def time(self):
        """Simulated time in seconds."""
        return self._sim.n_steps * self._dt

    @property
    def backend_report(self):
        """The chip model's report (wall times, modelled chip time, energy in J), or None."""
        return self._sim.backend_report()

    @property
    def build_stats(self):
        """Build wall time and decoder-cache use: total_s, solve_s, cache_hits, cache_misses."""
        return self._sim.build_stats()

    def close(self):
        """Closes the simulator; running or resetting it afterwards raises SimulatorClosed."""
        self.closed = True

    def run(self, time_in_seconds, progress_bar=None):
        """Simulates `time_in_seconds` (rounded to whole steps)."""
        if time_in_seconds < 0:
            raise ValidationError(
                f"Must be positive (got {time_in_seconds:g})", attr="time_in_seconds"
            )
        steps = int(np.round(float(time_in_seconds) / self.dt))
        if steps == 0:
            warnings.warn(
                f"{time_in_seconds} results in running for 0 timesteps. Simulator "
                f"still at time {self.time}."
            )
        else:
            self.run_steps(steps, progress_bar=progress_bar)

    def run_steps(self, steps, progress_bar=None):
        """Simulates `steps` time steps."""
        if self.closed:
            raise SimulatorClosed("Simulator cannot run because it is closed.")
        steps = int(steps)
        if steps < 0:
            raise ValidationError(f"Must be positive (got {steps})", attr="steps")
        if progress_bar is None:
            progress_bar = self.progress_bar
        with ProgressTracker(progress_bar, Progress("Simulating", "Simulation", steps)) as pt:
            if pt.total_progress is None or progress_bar is False:
                self._run(steps)
            else:
                chunk = max(1, steps // 100)
                done = 0
                while done < steps:
                    k = min(chunk, steps - done)
                    self._run(k)
                    done += k
                    pt.total_progress.step(k)

    def step(self):
        """Advances the simulation by one step."""
        if self.closed:
            raise SimulatorClosed("Simulator cannot run because it is closed.")
        self._run(1)

    def reset(self, seed=None):
        """Back to time 0 with the same built model; a new `seed` changes the processes'
        random sequences (not the built objects), as in Nengo."""
        if self.closed:
            raise SimulatorClosed("Cannot reset closed Simulator.")
        if seed is not None:
            self.seed = int(seed)
        self._sim.reset()
        rng = np.random.RandomState(self.seed)
        for p in self._tr.processes:
            p.make(rng)
        self._n_steps_seen = 0
        self.data.reset()

    def clear_probes(self):
        """Clears every probe's history (the simulation goes on from where it is)."""
        self._sim.clear_probes()
        self.data.reset()

    def trange(self, dt=None, sample_every=None):
        """Times (s) of the recorded samples; ``sample_every`` as for a probe."""
        if dt is not None:
            if sample_every is not None:
                raise ValidationError(
                    "Cannot specify both `dt` and `sample_every`. Use `sample_every` only.",
                    attr="dt",
                    obj=self,
                )
            warnings.warn(
                "`dt` is deprecated. Use `sample_every` instead.", DeprecationWarning
            )
            sample_every = dt
        period = 1 if sample_every is None else sample_every / self.dt
        steps = np.arange(1, self.n_steps + 1)
        return self.dt * steps[steps % period < 1]

    # --------------------------------------------------------------------- internals
    def _run(self, steps):
        try:
            self._sim.run_steps(steps)
        except _scpg.SimulationFailed as e:
            raise SimulationError(str(e)) from None
        finally:
            self._n_steps_seen = self._sim.n_steps

    def _probe_rows(self, i):
        return np.array(self._sim.probe_data(i))

    def _built_ensemble(self, ens):
        info = self._tr.ens_info[ens]
        p = self._sim.ensemble_params(self._tr.ens_index[ens])
        if isinstance(ens.neuron_type, nengo.Direct):
            eye = np.eye(ens.dimensions)
            return BuiltEnsemble(
                eval_points=info["eval_points"],
                encoders=eye,
                intercepts=None,
                max_rates=None,
                scaled_encoders=eye,
                gain=None,
                bias=None,
            )
        return BuiltEnsemble(
            eval_points=p["eval_points"],
            encoders=p["encoders"],
            intercepts=np.asarray(info["intercepts"]),
            max_rates=np.asarray(info["max_rates"]),
            scaled_encoders=p["scaled_encoders"],
            gain=p["gain"],
            bias=p["bias"],
        )

    def _built_connection(self, conn):
        info = self._tr.conn_info[conn]
        p = self._sim.connection_params(self._tr.conn_index[conn])
        sample = info["sample"]
        if info["decoded"]:
            decoders = p["decoders"].T  # (size_mid, n_pre), Nengo's layout
            if conn.solver.weights:
                # the full (n_post, n_pre) matrix, transform and post encoders included
                weights = p["weights"].T
            elif sample is None:
                weights = decoders
            else:
                weights = _multiply(sample, decoders)
            solver_info = {"rmses": p["rmses"]} if len(p["rmses"]) else {}
        else:
            weights = sample
            solver_info = {}
        return BuiltConnection(
            eval_points=info["eval_points"],
            solver_info=solver_info,
            weights=weights,
            transform=conn.transform,
        )


def _multiply(x, y):
    """Nengo's transform product: vectors act as diagonal matrices."""
    if x.ndim <= 2 and y.ndim < 2:
        return x * y
    if x.ndim < 2 and y.ndim == 2:
        return x.reshape(-1, 1) * y
    return np.dot(x, y)


__all__ = ["Simulator", "UnsupportedError"]
