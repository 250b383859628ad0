"""Translation of a `nengo.Network` into the plain description that `nef` builds.

What is drawn here, and how: the per-object seeds come from Nengo's own `seed_network`, and each
distribution (encoders, max_rates, intercepts, eval_points, initial voltages, transforms) is
sampled by the Nengo distribution object itself with a `RandomState` seeded exactly as Nengo's
builder seeds it, in the builder's order. So a seed gives the same encoders, rates, intercepts and
eval points as `nengo.Simulator`. Everything downstream - gains and biases from max_rates and
intercepts, encoder normalisation, activities, decoder solves, the simulation - is computed by
`nef` in Rust. Functions of decoded connections are evaluated here at the eval points (as Nengo
does), once, and handed over as target values.

Anything that cannot be simulated faithfully raises `UnsupportedError`, naming the object, the
parameter and its value.
"""

import warnings

import numpy as np

import nengo
from nengo.builder.ensemble import gen_eval_points
from nengo.builder.network import seed_network
from nengo.dists import Distribution, get_samples
from nengo.exceptions import BuildError, NengoWarning, SimulationError
from nengo.utils.least_squares_solvers import Cholesky


class UnsupportedError(BuildError):
    """An object or parameter that the scpg backend cannot simulate faithfully."""

    def __init__(self, obj, param, value, hint=""):
        msg = f"{obj}: {param} = {value!r} is not supported by the scpg backend"
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)
        self.obj, self.param, self.value = obj, param, value


def _f64(x):
    return np.ascontiguousarray(x, dtype=np.float64)


def _indices(slc, size):
    """The indices a Nengo slice (None, slice object or list of ints) selects from `size`
    values."""
    if slc is None:
        return np.arange(size)
    return np.arange(size)[slc]


def _as_range(idx):
    """(start, stop) when `idx` is a contiguous increasing run, else None."""
    if len(idx) == 0:
        return None
    if np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return (int(idx[0]), int(idx[0]) + len(idx))
    return None


def _synapse(syn, obj):
    """A Nengo synapse as a description tuple (None = no filter)."""
    if syn is None:
        return None
    if isinstance(syn, nengo.synapses.Alpha) and type(syn) is nengo.synapses.Alpha:
        return ("alpha", float(syn.tau))
    if type(syn) is nengo.synapses.Lowpass:
        return ("lowpass", float(syn.tau))
    if type(syn) is nengo.synapses.LinearFilter:
        if syn.method != "zoh":
            raise UnsupportedError(
                obj, "synapse.method", syn.method, "only zero-order hold ('zoh')"
            )
        return (
            "linear",
            _f64(np.atleast_1d(syn.num)),
            _f64(np.atleast_1d(syn.den)),
            bool(syn.analog),
        )
    raise UnsupportedError(
        obj, "synapse", syn, "supported: None, Lowpass, Alpha, LinearFilter"
    )


def _neuron(nt, ens):
    """A Nengo neuron type as a description dict."""
    t = type(nt)
    if t is nengo.Direct:
        return {"type": "Direct"}
    if t is nengo.LIF:
        return {
            "type": "LIF",
            "tau_rc": float(nt.tau_rc),
            "tau_ref": float(nt.tau_ref),
            "min_voltage": float(nt.min_voltage),
            "amplitude": float(nt.amplitude),
        }
    if t is nengo.LIFRate:
        return {
            "type": "LIFRate",
            "tau_rc": float(nt.tau_rc),
            "tau_ref": float(nt.tau_ref),
            "amplitude": float(nt.amplitude),
        }
    if t is nengo.RectifiedLinear:
        return {"type": "RectifiedLinear", "amplitude": float(nt.amplitude)}
    if t is nengo.SpikingRectifiedLinear:
        return {"type": "SpikingRectifiedLinear", "amplitude": float(nt.amplitude)}
    if t is nengo.Sigmoid:
        return {"type": "Sigmoid", "tau_ref": float(nt.tau_ref)}
    if t is nengo.Tanh:
        return {"type": "Tanh", "tau_ref": float(nt.tau_ref)}
    # RegularSpiking, or a subclass that only changes its constructor (as Nengo's tests'
    # SpikingTanh does): the same step and state
    if (
        isinstance(nt, nengo.RegularSpiking)
        and type(nt).step is nengo.RegularSpiking.step
        and type(nt).make_state is nengo.RegularSpiking.make_state
    ):
        base = _neuron(nt.base_type, ens)
        if base["type"] not in ("LIFRate", "RectifiedLinear", "Sigmoid", "Tanh"):
            raise UnsupportedError(ens, "neuron_type.base_type", nt.base_type, "a rate type")
        return {"type": "RegularSpiking", "amplitude": float(nt.amplitude), "base": base}
    raise UnsupportedError(
        ens,
        "neuron_type",
        nt,
        "supported: LIF, LIFRate, RectifiedLinear, SpikingRectifiedLinear, Sigmoid, Tanh, "
        "RegularSpiking (of LIFRate, RectifiedLinear, Sigmoid, Tanh), Direct",
    )


class Translation:
    """The description of one network, and what the Simulator needs to map results back."""

    def __init__(self, network, dt, seeds, seeded):
        self.network = network
        self.dt = dt
        self.seeds = seeds
        self.ens_index = {}
        self.node_index = {}
        self.conn_index = {}
        self.probe_index = {}
        self.ens_info = {}  # ens -> dict(max_rates, intercepts, eval_points)
        self.conn_info = {}  # conn -> dict(eval_points, transform, kind)
        self.probe_slices = {}  # probe -> index array applied in Python, or None
        self.const_probes = {}  # probe of a connection's weights -> the connection
        self.processes = []  # (node, step-function holder) rebuilt on reset
        self.desc = {"ensembles": [], "nodes": [], "connections": [], "probes": []}

    # ------------------------------------------------------------------ ensembles
    def ensemble(self, ens):
        if ens.noise is not None:
            raise UnsupportedError(ens, "noise", ens.noise)
        neuron = _neuron(ens.neuron_type, ens)
        rng = np.random.RandomState(self.seeds[ens])
        # the unit-ball points; nef multiplies them by the radius like Nengo does
        unit_ep = gen_eval_points(ens, ens.eval_points, rng=rng, scale_eval_points=False)
        d = {
            "label": ens.label or str(ens),
            "n_neurons": ens.n_neurons,
            "dimensions": ens.dimensions,
            "radius": float(ens.radius),
            "neuron": neuron,
            "normalize_encoders": bool(ens.normalize_encoders),
            "eval_points": _f64(unit_ep),
            "seed": int(self.seeds[ens]),
        }
        info = {"eval_points": _f64(unit_ep) * ens.radius}
        if neuron["type"] != "Direct":
            if isinstance(ens.encoders, Distribution):
                enc = get_samples(ens.encoders, ens.n_neurons, ens.dimensions, rng=rng)
            else:
                enc = np.array(ens.encoders, dtype=np.float64, ndmin=2)
            d["encoders"] = _f64(enc)
            if ens.gain is not None and ens.bias is not None:
                gain = get_samples(ens.gain, ens.n_neurons, rng=rng)
                bias = get_samples(ens.bias, ens.n_neurons, rng=rng)
                d["gain"], d["bias"] = _f64(gain), _f64(bias)
                if (
                    ens.max_rates is not nengo.Ensemble.max_rates.default
                    or ens.intercepts is not nengo.Ensemble.intercepts.default
                ):
                    warnings.warn(
                        NengoWarning(
                            f"Specifying the gains and biases for {ens} imposes a set of "
                            "maximum firing rates and intercepts. Further specifying either "
                            "max_rates or intercepts has no effect."
                        )
                    )
                info["max_rates"], info["intercepts"] = ens.neuron_type.max_rates_intercepts(
                    _f64(gain), _f64(bias)
                )
            elif ens.gain is not None or ens.bias is not None:
                raise BuildError(
                    f"gain or bias set for {ens}, but not both. Solving for one given the "
                    "other is not implemented."
                )
            else:
                max_rates = get_samples(ens.max_rates, ens.n_neurons, rng=rng)
                intercepts = get_samples(ens.intercepts, ens.n_neurons, rng=rng)
                d["max_rates"], d["intercepts"] = _f64(max_rates), _f64(intercepts)
                info["max_rates"], info["intercepts"] = d["max_rates"], d["intercepts"]
            # the neurons' initial state, from the ensemble's second stream (Nengo: seed + 1)
            state = ens.neuron_type.make_state(
                ens.n_neurons, rng=np.random.RandomState(self.seeds[ens] + 1)
            )
            for key, value in state.items():
                if key == "voltage":
                    d["initial_voltage"] = _f64(value)
                elif key == "refractory_time":
                    if np.any(np.asarray(value) != 0):
                        raise UnsupportedError(
                            ens,
                            "neuron_type.initial_state['refractory_time']",
                            ens.neuron_type.initial_state.get("refractory_time"),
                            "refractory times start at 0",
                        )
                else:
                    raise UnsupportedError(ens, "neuron_type state", key)
        self.ens_index[ens] = len(self.desc["ensembles"])
        self.ens_info[ens] = info
        self.desc["ensembles"].append(d)

    # ------------------------------------------------------------------ nodes
    def node(self, node, process_rng):
        size_in, size_out = node.size_in, node.size_out
        d = {
            "label": node.label or str(node),
            "size_in": size_in,
            "size_out": size_out,
        }
        out = node.output
        if out is None:
            d["kind"] = "passthrough"
        elif isinstance(out, nengo.Process):
            holder = _ProcessStep(node, out, self.dt, node in self.read_nodes)
            holder.make(process_rng)
            self.processes.append(holder)
            d["kind"] = "time_input" if size_in > 0 else "time"
            d["fn"] = holder.call_tx if size_in > 0 else holder.call_t
        elif callable(out):
            # called by Rust with (t) or (t, x); Rust converts and checks what it returns
            d["kind"] = "time_input" if size_in > 0 else "time"
            d["fn"] = out
        elif isinstance(out, (np.ndarray, list, tuple, float, int, np.number)):
            d["kind"] = "constant"
            d["value"] = _f64(np.ravel(out))
        else:
            raise BuildError(f"{node}: Invalid node output type {type(out).__name__!r}")
        self.node_index[node] = len(self.desc["nodes"])
        self.desc["nodes"].append(d)

    # ------------------------------------------------------------------ connections
    def _check_in_network(self, obj, owner):
        """A BuildError naming `owner` if `obj` (an ensemble, its neurons or a node) is not in
        the network being built."""
        base = obj.ensemble if isinstance(obj, nengo.ensemble.Neurons) else obj
        if isinstance(base, (nengo.Ensemble, nengo.Node)) and not (
            base in self.ens_index or base in self.node_index
        ):
            raise BuildError(f"{owner}: {obj} is not part of the network being built")

    def _end(self, obj, conn):
        self._check_in_network(obj, conn)
        if isinstance(obj, nengo.Ensemble):
            return ("ens", self.ens_index[obj]), obj.size_in
        if isinstance(obj, nengo.ensemble.Neurons):
            if isinstance(obj.ensemble.neuron_type, nengo.Direct):
                raise BuildError(f"{conn}: Direct-mode ensembles have no neurons")
            return ("neurons", self.ens_index[obj.ensemble]), obj.size_in
        if isinstance(obj, nengo.Node):
            return ("node", self.node_index[obj]), None
        raise UnsupportedError(conn, "pre/post", obj, "learning-rule ends are not supported")

    def connection(self, conn, to_node=None):
        """Translates `conn`; with `to_node` (a node index), a hidden copy of it into that node
        instead of its post (for probes of the connection's output)."""
        if conn.learning_rule_type is not None:
            raise UnsupportedError(conn, "learning_rule_type", conn.learning_rule_type)
        rng = np.random.RandomState(self.seeds[conn])
        pre_obj, post_obj = conn.pre_obj, conn.post_obj
        pre, _ = self._end(pre_obj, conn)
        post, _ = self._end(post_obj, conn)
        pre_size = pre_obj.size_out
        post_size = post_obj.size_in
        pre_idx = _indices(conn.pre_slice, pre_size)
        post_idx = _indices(conn.post_slice, post_size)
        if to_node is not None:
            post = ("node", to_node)
            post_size = conn.size_out
            post_idx = np.arange(post_size)
        size_mid = conn.size_mid
        decoded = (
            isinstance(pre_obj, nengo.Ensemble)
            and not isinstance(pre_obj.neuron_type, nengo.Direct)
        )
        d = {
            "label": conn.label or str(conn),
            "pre": pre,
            "post": post,
            "synapse": _synapse(conn.synapse, conn),
            "weights": False,
            "size_mid": size_mid,
        }
        info = {"eval_points": None, "decoded": decoded}
        solver = conn.solver
        if decoded:
            d["weights"] = bool(solver.weights)
            if conn.eval_points is None:
                ep = self.ens_info[pre_obj]["eval_points"]
            else:
                ep = _f64(
                    gen_eval_points(
                        pre_obj, conn.eval_points, rng=rng, scale_eval_points=conn.scale_eval_points
                    )
                )
                d["eval_points"] = ep
            info["eval_points"] = ep
            d["targets"] = _f64(_targets(conn, ep, size_mid))
            d["solver"] = _solver(solver, conn)
            if type(solver) is nengo.solvers.NoSolver:
                d["weights"] = bool(solver.weights)
                # Nengo's NoSolver build uses no eval points
                info["eval_points"] = None
            if solver.weights and not isinstance(post_obj, nengo.Ensemble):
                raise BuildError(f"{conn}: weight solvers only work for ensemble to ensemble")
        else:
            # Nengo does not solve for connections from nodes, neurons or Direct ensembles:
            # their solver is not used
            rng_range = _as_range(pre_idx)
            if conn.function is not None:
                f = conn.function
                if isinstance(f, np.ndarray):
                    raise BuildError(
                        f"{conn}: an array function needs a pre ensemble with neurons (it gives "
                        "target values at eval points)"
                    )
                full = np.array_equal(pre_idx, np.arange(pre_size))
                # called by Rust with x (a float64 array); Rust converts what it returns
                d["function"] = f if full else (lambda x, f=f, idx=pre_idx: f(x[idx]))
            elif rng_range is not None:
                d["pre_range"] = rng_range
        transform, info["sample"] = _transform(conn, rng, decoded)
        # the selection of pre values (when not a contiguous range, and not done by a function
        # or by the targets) and the scattering into post values go into the transform
        if not decoded and conn.function is None and _as_range(pre_idx) is None:
            sel = np.zeros((len(pre_idx), pre_size))
            sel[np.arange(len(pre_idx)), pre_idx] = 1.0
            transform = _as_matrix(transform, size_mid) @ sel
        post_range = _as_range(post_idx)
        if post_range is not None:
            d["post_range"] = post_range
        else:
            scatter = np.zeros((post_size, len(post_idx)))
            np.add.at(scatter, (post_idx, np.arange(len(post_idx))), 1.0)
            transform = scatter @ _as_matrix(transform, len(post_idx))
        info["transform"] = transform
        if transform is not None:
            d["transform"] = transform if np.isscalar(transform) else _f64(transform)
        if to_node is None:
            self.conn_index[conn] = len(self.desc["connections"])
            self.conn_info[conn] = info
        self.desc["connections"].append(d)

    def _hidden_output(self, conn, probe):
        """A passthrough node that receives a copy of `conn` (same decoders, transform and
        synapse), so its output is the connection's output (Nengo's `conn` 'output' signal,
        before the post's slice and gains)."""
        if conn.solver.weights:
            raise UnsupportedError(
                probe, "target", conn, "the output of a weights=True connection is not probeable"
            )
        idx = len(self.desc["nodes"])
        self.desc["nodes"].append(
            {
                "label": f"output of {conn}",
                "kind": "passthrough",
                "size_in": conn.size_out,
                "size_out": conn.size_out,
            }
        )
        self.connection(conn, to_node=idx)
        return idx

    # ------------------------------------------------------------------ probes
    def probe(self, probe):
        # probe.obj is the probed object itself (probe.target may be a sliced view of it)
        target, attr = probe.obj, probe.attr
        self._check_in_network(target, probe)
        if isinstance(target, nengo.Ensemble):
            kind, size = ("ens", self.ens_index[target]), target.size_out
            attrs = {"decoded_output": "decoded", "input": "input"}
        elif isinstance(target, nengo.ensemble.Neurons):
            if isinstance(target.ensemble.neuron_type, nengo.Direct):
                raise BuildError(f"{probe}: Direct-mode ensembles have no neurons")
            kind, size = ("neurons", self.ens_index[target.ensemble]), target.size_out
            attrs = {"output": "spikes", "input": "current"}
            if "voltage" in target.ensemble.neuron_type.state:
                attrs["voltage"] = "voltage"
        elif isinstance(target, nengo.Node):
            kind, size = ("node", self.node_index[target]), target.size_out
            attrs = {"output": "decoded"}
        elif isinstance(target, nengo.Connection):
            if target not in self.conn_index:
                raise BuildError(f"{probe}: {target} is not part of the network being built")
            if attr == "weights":
                info = self.conn_info[target]
                if not info["decoded"] and info["sample"] is None:
                    raise BuildError(
                        f"{probe}: the weights of {target} cannot be probed: it has no transform"
                    )
                # without learning the weights are constant: every sample is the built weights
                self.const_probes[probe] = target
                return
            if attr == "output":
                kind, size = ("node", self._hidden_output(target, probe)), target.size_out
                attrs = {"output": "decoded"}
            elif attr == "input":
                # Nengo's connection input is the pre object's whole output (neuron outputs for
                # a decoded connection)
                pre = target.pre_obj
                if isinstance(pre, nengo.Ensemble) and not isinstance(
                    pre.neuron_type, nengo.Direct
                ):
                    kind, size, attrs = (
                        ("neurons", self.ens_index[pre]),
                        pre.n_neurons,
                        {"input": "spikes"},
                    )
                elif isinstance(pre, nengo.ensemble.Neurons):
                    kind, size, attrs = (
                        ("neurons", self.ens_index[pre.ensemble]),
                        pre.size_out,
                        {"input": "spikes"},
                    )
                elif isinstance(pre, nengo.Ensemble):
                    kind, size, attrs = (
                        ("ens", self.ens_index[pre]),
                        pre.size_out,
                        {"input": "decoded"},
                    )
                else:
                    kind, size, attrs = (
                        ("node", self.node_index[pre]),
                        pre.size_out,
                        {"input": "decoded"},
                    )
            else:
                raise UnsupportedError(
                    probe, "attr", attr, "connections: 'output', 'input', 'weights'"
                )
        else:
            raise UnsupportedError(
                probe, "target", target, "probe ensembles, neurons, nodes or connections"
            )
        if attr not in attrs:
            raise UnsupportedError(probe, "attr", attr, f"supported here: {sorted(attrs)}")
        d = {
            "target": kind,
            "attr": attrs[attr],
            "synapse": _synapse(probe.synapse, probe),
            "sample_every": None if probe.sample_every is None else float(probe.sample_every),
        }
        if attrs[attr] == "decoded" and isinstance(target, nengo.Ensemble):
            solver = probe.solver
            if type(solver) is not nengo.solvers.LstsqL2 or solver.weights:
                raise UnsupportedError(probe, "solver", solver, "decoded probes use LstsqL2")
            d["reg"] = float(solver.reg)
        idx = _indices(probe.slice, size)
        r = _as_range(idx)
        if r is not None:
            if r != (0, size):
                d["range"] = r
            self.probe_slices[probe] = None
        else:
            self.probe_slices[probe] = idx
        self.probe_index[probe] = len(self.desc["probes"])
        self.desc["probes"].append(d)


def _targets(conn, ep, size_mid):
    """Nengo's `get_targets`: the function's values at the eval points."""
    f = conn.function
    if f is None:
        return ep[:, conn.pre_slice]
    if isinstance(f, np.ndarray):
        return f
    targets = np.zeros((len(ep), size_mid))
    for i, x in enumerate(ep[:, conn.pre_slice]):
        out = f(x)
        if out is None:
            raise BuildError(
                f"Building {conn}: Connection function returned None. Cannot solve for "
                "decoders."
            )
        try:
            targets[i] = out
        except ValueError:
            if not isinstance(out, (tuple, list)):
                raise
            targets[i] = np.hstack(out)
    return targets


def _solver(solver, conn):
    t = type(solver)
    if t in (nengo.solvers.LstsqL2, nengo.solvers.LstsqL2nz):
        if type(solver.solver) is not Cholesky:
            raise UnsupportedError(
                conn, "solver.solver", solver.solver, "only the Cholesky subsolver"
            )
        return ("l2" if t is nengo.solvers.LstsqL2 else "l2nz", float(solver.reg))
    if t is nengo.solvers.NoSolver:
        n = conn.pre_obj.n_neurons
        if solver.values is None:
            return ("given", np.zeros((n, conn.size_mid)))
        values = np.asarray(solver.values, dtype=np.float64)
        if values.shape != (n, conn.size_mid):
            raise BuildError(
                f"{conn}: NoSolver values of shape {values.shape}, expected "
                f"({n}, {conn.size_mid}) (pre neurons, function size)"
            )
        return ("given", _f64(values))
    raise UnsupportedError(
        conn, "solver", solver, "supported: LstsqL2, LstsqL2nz (Cholesky), NoSolver"
    )


def _conv_matrix(conv, kernel):
    """The dense (size_out x size_in) matrix of a Convolution / ConvolutionTranspose with the
    given kernel: Nengo's own convolution operator applied to each unit input vector (the map is
    linear, so its columns are its responses to the unit vectors)."""
    from nengo.builder.signal import Signal
    from nengo.builder.transforms import ConvInc, ConvTransposeInc

    w_sig = Signal(kernel, readonly=True)
    x_sig = Signal(shape=(conv.size_in,))
    y_sig = Signal(shape=(conv.size_out,))
    op = (ConvTransposeInc if isinstance(conv, nengo.transforms.ConvolutionTranspose) else ConvInc)(
        w_sig, x_sig, y_sig, conv
    )
    x = np.zeros(conv.size_in)
    y = np.zeros(conv.size_out)
    step = op.make_step({w_sig: kernel, x_sig: x, y_sig: y}, 0.001, None)
    m = np.zeros((conv.size_out, conv.size_in))
    for i in range(conv.size_in):
        x[:] = 0.0
        x[i] = 1.0
        y[:] = 0.0
        step()
        m[:, i] = y
    return m


def _transform(conn, rng, decoded):
    """The connection's transform for nef - None (identity), a float, or a 2-D array - and
    Nengo's sampled weights (what `sim.data[conn].weights` shows). Sparse and
    convolution transforms are linear maps too: they become their dense matrices (exact, at the
    cost of memory), and, as in Nengo, they are not allowed on decoded connections."""
    tr = conn.transform
    if isinstance(tr, nengo.transforms.NoTransform):
        return None, None
    if isinstance(tr, (nengo.transforms.Sparse, nengo.transforms.Convolution, nengo.transforms.ConvolutionTranspose)):
        kind = "sparse" if isinstance(tr, nengo.transforms.Sparse) else "convolution"
        if decoded:
            raise BuildError(
                f"{conn}: applying a {kind} transform to a decoded connection is not supported"
            )
        w = tr.sample(rng=rng)
        if kind == "sparse":
            # (Nengo's own allocation: a scipy matrix, or dense with its warning without scipy)
            a = w.allocate() if hasattr(w, "allocate") else w
            dense = a.toarray() if hasattr(a, "toarray") else np.asarray(a)
            return np.asarray(dense, dtype=np.float64), w
        if tr.dimensions > 2:
            raise UnsupportedError(conn, "transform", tr, "convolutions of 1 or 2 dimensions")
        return _conv_matrix(tr, np.asarray(w, dtype=np.float64)), w
    if type(tr) is not nengo.transforms.Dense:
        raise UnsupportedError(
            conn, "transform", tr, "supported: scalars, arrays, Dense, Sparse, Convolution"
        )
    w = np.asarray(tr.sample(rng=rng), dtype=np.float64)
    if w.ndim == 0:
        return float(w), w
    if w.ndim == 1:
        return np.diag(w), w
    return w, w


def _as_matrix(transform, n):
    if transform is None:
        return np.eye(n)
    if np.isscalar(transform):
        return transform * np.eye(n)
    return transform


def _check_out(obj, y, size_out, t):
    if size_out == 0:
        return np.zeros(0)
    if y is None:
        raise SimulationError(f"{obj}: the output function returned None at t = {t:g} s")
    try:
        y = np.asarray(y, dtype=np.float64).ravel()
    except (TypeError, ValueError) as e:
        raise SimulationError(
            f"{obj}: the output function returned {y!r} at t = {t:g} s, not numbers ({e})"
        ) from None
    if y.size != size_out:
        raise SimulationError(
            f"{obj}: the output function returned {y.size} values at t = {t:g} s, "
            f"expected {size_out}"
        )
    return y


def _coerce(y):
    """A function's return value as a flat float64 array, as Nengo reads it (lists of arrays are
    stacked); Rust calls this only for values it cannot read directly."""
    if isinstance(y, (tuple, list)):
        try:
            return np.asarray(y, dtype=np.float64).ravel()
        except ValueError:
            return np.hstack(y).astype(np.float64).ravel()
    return np.asarray(y, dtype=np.float64).ravel()


class _ProcessStep:
    """A node's Process: Nengo's own step function, made again on every reset. A step that
    returns None gives zeros when nothing reads the node (Nengo writes NaN into an output that
    nothing reads); when something does, it is an error."""

    def __init__(self, node, process, dt, read):
        self.node, self.process, self.dt, self.read = node, process, dt, read
        self.step = None

    def make(self, sim_rng):
        shape_in = (self.node.size_in,)
        shape_out = (self.node.size_out,)
        rng = self.process.get_rng(sim_rng)
        state = self.process.make_state(shape_in, shape_out, self.dt)
        self.step = self.process.make_step(shape_in, shape_out, self.dt, rng, state)

    def _out(self, y, t):
        if y is None and not self.read:
            return np.zeros(self.node.size_out)
        return _check_out(self.node, y, self.node.size_out, t)

    def call_t(self, t):
        return self._out(self.step(t), t)

    def call_tx(self, t, x):
        return self._out(self.step(t, x), t)


def translate(network, dt, sim_seed):
    """The description of `network`, with Nengo's per-object seeds."""
    seeds, seeded = {}, {}
    seed_network(network, seeds, seeded)
    tr = Translation(network, dt, seeds, seeded)
    tr.read_nodes = {c.pre_obj for c in network.all_connections} | {
        p.obj for p in network.all_probes
    }
    process_rng = np.random.RandomState(sim_seed)
    for ens in network.all_ensembles:
        tr.ensemble(ens)
    for node in network.all_nodes:
        tr.node(node, process_rng)
    for conn in network.all_connections:
        tr.connection(conn)
    for probe in network.all_probes:
        tr.probe(probe)
    return tr
