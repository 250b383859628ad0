#!/usr/bin/env python3
"""Nengo 4.1 reference oracle for the `nef` parity tests.

Protocol: read ONE JSON object `{"cmd": "<name>", ...args}` from stdin, write ONE JSON object
to stdout. Nothing else is written to stdout (anything printed while computing is sent to
stderr). On bad input or any failure: a message on stderr and exit status 1.

Commands (see README.md next to this file): gain_bias, max_rates_intercepts, lif_rates,
lif_trace, relu, spiking_relu_trace, neuron_curves, regular_spiking_trace, decoders, betaincinv,
delay_table, synapse, channel_rmse.

Units: times in s, rates in Hz, currents dimensionless (threshold 1).
"""

import json
import math
import sys
import warnings

# Everything printed while importing/computing goes to stderr; only the reply goes to stdout.
_REAL_STDOUT = sys.stdout
sys.stdout = sys.stderr
warnings.showwarning = lambda message, category, filename, lineno, file=None, line=None: print(
    f"warning: {category.__name__}: {message} ({filename}:{lineno})", file=sys.stderr
)

import numpy as np  # noqa: E402
import scipy.special  # noqa: E402

import nengo  # noqa: E402

REQUIRED_NENGO = "4.1.0"

# The decoder cache only saves time and writes to the home directory; results are identical.
nengo.rc["decoder_cache"]["enabled"] = "False"


class InputError(Exception):
    """Bad request: names the key and what is allowed."""


# ---------------------------------------------------------------------------------------------
# Input validation helpers
# ---------------------------------------------------------------------------------------------


def _get(args, key):
    if key not in args:
        raise InputError(f"missing key '{key}'")
    return args[key]


def _number(args, key, low=None, high=None, low_open=False, high_open=False, integer=False):
    """A finite number `args[key]` within [low, high] (open ends as requested)."""
    v = _get(args, key)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"key '{key}' must be a number, got {type(v).__name__}")
    if integer:
        if isinstance(v, float) and not v.is_integer():
            raise InputError(f"key '{key}' must be an integer, got {v!r}")
        v = int(v)
    else:
        v = float(v)
    if not math.isfinite(v):
        raise InputError(f"key '{key}' must be finite, got {v!r}")
    lo_bad = low is not None and (v <= low if low_open else v < low)
    hi_bad = high is not None and (v >= high if high_open else v > high)
    if lo_bad or hi_bad:
        lb = "(" if low_open or low is None else "["
        hb = ")" if high_open or high is None else "]"
        lo = "-inf" if low is None else repr(low)
        hi = "inf" if high is None else repr(high)
        raise InputError(f"key '{key}' = {v!r} is outside the allowed range {lb}{lo}, {hi}{hb}")
    return v


def _array(args, key, ndim, shape=None, min_len=1):
    """A finite float64 array of `ndim` dimensions from `args[key]` (optionally of `shape`)."""
    v = _get(args, key)
    try:
        a = np.array(v, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"key '{key}' must be a {ndim}-D array of numbers (rectangular): {e}")
    if a.ndim != ndim:
        raise InputError(f"key '{key}' must be a {ndim}-D array, got {a.ndim}-D shape {a.shape}")
    if a.size < min_len or (ndim > 1 and min(a.shape) < 1):
        raise InputError(f"key '{key}' must be non-empty, got shape {a.shape}")
    if shape is not None:
        for axis, (got, want) in enumerate(zip(a.shape, shape)):
            if want is not None and got != want:
                raise InputError(
                    f"key '{key}' has length {got} along axis {axis}, expected {want}"
                )
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        idx = tuple(int(i) for i in bad[0])
        raise InputError(f"key '{key}' has a non-finite value {float(a[idx])!r} at index {list(idx)}")
    return a


def _same_len(key_a, a, key_b, b):
    if a.shape[0] != b.shape[0]:
        raise InputError(
            f"keys '{key_a}' and '{key_b}' must have the same length, "
            f"got {a.shape[0]} and {b.shape[0]}"
        )


def _precision(args):
    """Optional key 'precision': 32 or 64 (Nengo's rc precision.bits; default 64). Sets it for
    this process (one request per process) and returns the float dtype."""
    bits = args.get("precision", 64)
    if bits not in (32, 64) or isinstance(bits, bool):
        raise InputError(f"key 'precision' = {bits!r} must be 32 or 64")
    nengo.rc["precision"]["bits"] = str(bits)
    return np.float32 if bits == 32 else np.float64


def _lif_params(args):
    tau_rc = _number(args, "tau_rc", low=0.0, low_open=True)
    tau_ref = _number(args, "tau_ref", low=0.0)
    return tau_rc, tau_ref


def _floats(a):
    """A numpy array as nested lists of Python floats (full precision in JSON)."""
    return np.asarray(a, dtype=np.float64).tolist()


# ---------------------------------------------------------------------------------------------
# Commands
# ---------------------------------------------------------------------------------------------


def cmd_gain_bias(args):
    tau_rc, tau_ref = _lif_params(args)
    max_rates = _array(args, "max_rates", 1)
    intercepts = _array(args, "intercepts", 1)
    _same_len("max_rates", max_rates, "intercepts", intercepts)
    if np.any(max_rates <= 0):
        i = int(np.argmax(max_rates <= 0))
        raise InputError(f"key 'max_rates'[{i}] = {float(max_rates[i])!r} must be > 0 Hz")
    gain, bias = nengo.LIF(tau_rc=tau_rc, tau_ref=tau_ref).gain_bias(max_rates, intercepts)
    return {"gain": _floats(gain), "bias": _floats(bias)}


def cmd_max_rates_intercepts(args):
    tau_rc, tau_ref = _lif_params(args)
    gain = _array(args, "gain", 1)
    bias = _array(args, "bias", 1)
    _same_len("gain", gain, "bias", bias)
    if np.any(gain == 0):
        i = int(np.argmax(gain == 0))
        raise InputError(f"key 'gain'[{i}] must be non-zero")
    max_rates, intercepts = nengo.LIF(tau_rc=tau_rc, tau_ref=tau_ref).max_rates_intercepts(
        gain, bias
    )
    return {"max_rates": _floats(max_rates), "intercepts": _floats(intercepts)}


def cmd_lif_rates(args):
    tau_rc, tau_ref = _lif_params(args)
    j = _array(args, "j", 1)
    # NeuronType.current: x (1-D) becomes a column, J = gain * x + bias; gain = 1, bias = 0
    # gives J = j exactly. LIFRate.rates applies the LIFRate formula; result shape (n, 1).
    rates = nengo.LIFRate(tau_rc=tau_rc, tau_ref=tau_ref).rates(j, 1.0, 0.0)
    return {"rates": _floats(np.asarray(rates).reshape(-1))}


def cmd_lif_trace(args):
    tau_rc, tau_ref = _lif_params(args)
    dt = _number(args, "dt", low=0.0, low_open=True)
    min_voltage = _number(args, "min_voltage", high=0.0)
    v0 = _array(args, "v0", 1)
    n = v0.shape[0]
    currents = _array(args, "currents", 2, shape=(None, n))
    dtype = _precision(args)
    lif = nengo.LIF(tau_rc=tau_rc, tau_ref=tau_ref, min_voltage=min_voltage)
    # the simulator's signals in the rc precision (its LIF step is this NumPy code on them)
    voltage = v0.astype(dtype)
    refractory_time = np.zeros(n, dtype=dtype)
    output = np.zeros(n, dtype=dtype)
    vs, rs, ss = [], [], []
    for step_j in currents:
        J = np.array(step_j, dtype=dtype)
        lif.step(dt, J, output, voltage, refractory_time)
        vs.append(voltage.tolist())
        rs.append(refractory_time.tolist())
        ss.append([1 if o > 0 else 0 for o in output])
    return {"voltage": vs, "refractory_time": rs, "spiked": ss}


def cmd_relu(args):
    """RectifiedLinear / SpikingRectifiedLinear: gain and bias, their inverse, and rates."""
    amplitude = _number(args, "amplitude", low=0.0, low_open=True)
    max_rates = _array(args, "max_rates", 1)
    intercepts = _array(args, "intercepts", 1)
    _same_len("max_rates", max_rates, "intercepts", intercepts)
    if np.any(intercepts >= 1):
        i = int(np.argmax(intercepts >= 1))
        raise InputError(f"key 'intercepts'[{i}] = {float(intercepts[i])!r} must be < 1")
    j = _array(args, "j", 1)
    out = {}
    for name, cls in (
        ("rate", nengo.RectifiedLinear),
        ("spiking", nengo.SpikingRectifiedLinear),
    ):
        nt = cls(amplitude=amplitude)
        gain, bias = nt.gain_bias(max_rates, intercepts)
        m, c = nt.max_rates_intercepts(gain, bias)
        rates = nt.rates(j, 1.0, 0.0)
        out[name] = {
            "gain": _floats(gain),
            "bias": _floats(bias),
            "max_rates": _floats(m),
            "intercepts": _floats(c),
            "rates": _floats(np.asarray(rates).reshape(-1)),
        }
    return out


def cmd_spiking_relu_trace(args):
    """SpikingRectifiedLinear.step over given currents: voltages and spike counts per step."""
    amplitude = _number(args, "amplitude", low=0.0, low_open=True)
    dt = _number(args, "dt", low=0.0, low_open=True)
    v0 = _array(args, "v0", 1)
    n = v0.shape[0]
    currents = _array(args, "currents", 2, shape=(None, n))
    nt = nengo.SpikingRectifiedLinear(amplitude=amplitude)
    voltage = v0.copy()
    output = np.zeros(n, dtype=np.float64)
    vs, counts = [], []
    for step_j in currents:
        nt.step(dt, np.array(step_j, dtype=np.float64), output, voltage)
        vs.append(voltage.tolist())
        counts.append([int(round(o * dt / amplitude)) for o in output])
    return {"voltage": vs, "spikes": counts}


_RATE_TYPES = {
    "LIFRate": (nengo.LIFRate, ("tau_rc", "tau_ref", "amplitude")),
    "RectifiedLinear": (nengo.RectifiedLinear, ("amplitude",)),
    "Sigmoid": (nengo.Sigmoid, ("tau_ref",)),
    "Tanh": (nengo.Tanh, ("tau_ref",)),
}
_SPIKING_TYPES = {
    "LIF": (nengo.LIF, ("tau_rc", "tau_ref", "min_voltage", "amplitude")),
    "SpikingRectifiedLinear": (nengo.SpikingRectifiedLinear, ("amplitude",)),
}


def _neuron_type(spec, key="neuron_type", rate_only=False):
    """A Nengo neuron type from `{"type": name, <parameters>}`; `RegularSpiking` takes
    `base` (a rate type's spec) and `amplitude`. Parameters left out take Nengo's defaults."""
    if not isinstance(spec, dict) or not isinstance(spec.get("type"), str):
        raise InputError(f"key '{key}' must be an object with a string 'type'")
    name = spec["type"]
    if name == "RegularSpiking" and not rate_only:
        allowed = {"type", "base", "amplitude"}
        extra = sorted(set(spec) - allowed)
        if extra:
            raise InputError(f"key '{key}' has unknown keys {extra} (allowed: {sorted(allowed)})")
        base = _neuron_type(_get(spec, "base"), key=f"{key}.base", rate_only=True)
        kw = {}
        if "amplitude" in spec:
            kw["amplitude"] = _number(spec, "amplitude", low=0.0, low_open=True)
        return nengo.RegularSpiking(base, **kw)
    table = dict(_RATE_TYPES) if rate_only else {**_RATE_TYPES, **_SPIKING_TYPES}
    if name not in table:
        allowed = sorted(table) + ([] if rate_only else ["RegularSpiking"])
        raise InputError(f"key '{key}'.type = {name!r} must be one of {allowed}")
    cls, params = table[name]
    extra = sorted(set(spec) - {"type", *params})
    if extra:
        raise InputError(f"key '{key}' has unknown keys {extra} (allowed for {name}: {list(params)})")
    kw = {p: _number(spec, p) for p in params if p in spec}
    try:
        return cls(**kw)
    except Exception as e:  # Nengo's own parameter checks (e.g. tau_ref > 0)
        raise InputError(f"key '{key}': {name}({kw}) is invalid: {e}")


def cmd_neuron_curves(args):
    """Any neuron type: gain and bias, their inverse, and rates(j, gain=1, bias=0)."""
    nt = _neuron_type(_get(args, "neuron_type"))
    max_rates = _array(args, "max_rates", 1)
    intercepts = _array(args, "intercepts", 1)
    _same_len("max_rates", max_rates, "intercepts", intercepts)
    if np.any(intercepts >= 1):
        i = int(np.argmax(intercepts >= 1))
        raise InputError(f"key 'intercepts'[{i}] = {float(intercepts[i])!r} must be < 1")
    j = _array(args, "j", 1)
    gain, bias = nt.gain_bias(max_rates, intercepts)
    m, c = nt.max_rates_intercepts(gain, bias)
    rates = nt.rates(j, 1.0, 0.0)
    return {
        "gain": _floats(gain),
        "bias": _floats(bias),
        "max_rates": _floats(m),
        "intercepts": _floats(c),
        "rates": _floats(np.asarray(rates).reshape(-1)),
    }


def cmd_regular_spiking_trace(args):
    """RegularSpiking over given currents, as Nengo's builder runs it (two SimNeurons operators:
    the base type's step J -> rate_out, then RegularSpiking.step rate_out -> output, voltage):
    voltages and spike counts (negative for negative spikes) after each step."""
    nt = _neuron_type(_get(args, "neuron_type"))
    if not isinstance(nt, nengo.RegularSpiking):
        raise InputError("key 'neuron_type'.type must be 'RegularSpiking'")
    dt = _number(args, "dt", low=0.0, low_open=True)
    v0 = _array(args, "v0", 1)
    n = v0.shape[0]
    currents = _array(args, "currents", 2, shape=(None, n))
    voltage = v0.copy()
    rate_out = np.zeros(n, dtype=np.float64)
    output = np.zeros(n, dtype=np.float64)
    vs, counts = [], []
    for step_j in currents:
        nt.base_type.step(dt, np.array(step_j, dtype=np.float64), rate_out)
        nt.step(dt, rate_out, output, voltage)
        vs.append(voltage.tolist())
        counts.append([int(round(o * dt / nt.amplitude)) for o in output])
    return {"voltage": vs, "spikes": counts}


def cmd_decoders(args):
    reg = _number(args, "reg", low=0.0)
    A = _array(args, "activities", 2)
    Y = _array(args, "targets", 2)
    if A.shape[0] != Y.shape[0]:
        raise InputError(
            f"keys 'activities' ({A.shape[0]} rows) and 'targets' ({Y.shape[0]} rows) must "
            "have the same number of rows (eval points)"
        )
    if A.max() <= 0.0:
        # sigma = reg * max(A) would be 0 and A^T A singular: Nengo's Cholesky would fail.
        raise InputError("key 'activities' must have a positive maximum (some active neuron)")
    solver = args.get("solver", "LstsqL2")
    solvers = {"LstsqL2": nengo.solvers.LstsqL2, "LstsqL2nz": nengo.solvers.LstsqL2nz}
    if solver not in solvers:
        raise InputError(f"key 'solver' = {solver!r} must be one of {sorted(solvers)}")
    dtype = _precision(args)
    if dtype is np.float32:
        # the builder's targets are in the rc precision (get_targets), the solve in float64,
        # and the decoder signal is float32
        Y = Y.astype(np.float32)
    X, info = solvers[solver](reg=reg)(A, Y)
    X = X.astype(dtype)
    return {"decoders": _floats(X), "rmses": _floats(np.atleast_1d(info["rmses"]))}


def cmd_betaincinv(args):
    a = _array(args, "a", 1)
    b = _array(args, "b", 1)
    y = _array(args, "y", 1)
    _same_len("a", a, "b", b)
    _same_len("a", a, "y", y)
    for key, arr in (("a", a), ("b", b)):
        if np.any(arr <= 0):
            i = int(np.argmax(arr <= 0))
            raise InputError(f"key '{key}'[{i}] = {float(arr[i])!r} must be > 0")
    if np.any((y < 0) | (y > 1)):
        i = int(np.argmax((y < 0) | (y > 1)))
        raise InputError(f"key 'y'[{i}] = {float(y[i])!r} is outside the allowed range [0, 1]")
    return {"x": _floats(scipy.special.betaincinv(a, b, y))}


def _run(net, dt, steps):
    with nengo.Simulator(net, dt=dt, progress_bar=False, optimize=True) as sim:
        sim.run_steps(steps)
    return sim


def cmd_delay_table(args):
    dt = _number(args, "dt", low=0.0, low_open=True, high=0.1)
    steps = _number(args, "steps", low=1, high=1_000_000, integer=True)

    def stim_fn(t):
        return 1.0 if t > 2.5 * dt else 0.0

    cases = {}
    extra = {}

    def node_node(name, synapse):
        with nengo.Network(seed=0) as net:
            stim = nengo.Node(stim_fn)
            b = nengo.Node(size_in=1)
            nengo.Connection(stim, b, synapse=synapse)
            p = nengo.Probe(b)
        sim = _run(net, dt, steps)
        cases[name] = _floats(sim.data[p][:, 0])

    node_node("node_node_none", None)
    node_node("node_node_zero", 0)
    node_node("node_node_lowpass", 0.005)

    with nengo.Network(seed=0) as net:
        stim = nengo.Node(stim_fn)
        p = nengo.Probe(stim, synapse=0.005)
    sim = _run(net, dt, steps)
    cases["probe_lowpass"] = _floats(sim.data[p][:, 0])

    with nengo.Network(seed=0) as net:
        stim = nengo.Node(stim_fn)
        ens = nengo.Ensemble(1, 1, gain=[1.0], bias=[0.0], neuron_type=nengo.LIF())
        nengo.Connection(stim, ens.neurons, transform=10, synapse=None)
        p = nengo.Probe(ens.neurons, "input")
    sim = _run(net, dt, steps)
    cases["node_neurons_none"] = _floats(sim.data[p][:, 0])

    with nengo.Network(seed=0) as net:
        stim = nengo.Node(stim_fn)
        a = nengo.Ensemble(
            1,
            1,
            gain=[1.0],
            bias=[0.0],
            neuron_type=nengo.LIF(initial_state={"voltage": nengo.dists.Choice([0.0])}),
        )
        nengo.Connection(stim, a.neurons, transform=10, synapse=None)
        b = nengo.Ensemble(1, 1, gain=[1.0], bias=[0.0])
        nengo.Connection(a.neurons, b.neurons, transform=0.02, synapse=None)
        p_in = nengo.Probe(b.neurons, "input")
        p_spk = nengo.Probe(a.neurons, "output")
    sim = _run(net, dt, steps)
    cases["neurons_neurons_none"] = _floats(sim.data[p_in][:, 0])
    cases["neurons_spikes"] = _floats(sim.data[p_spk][:, 0])

    with nengo.Network(seed=0) as net:
        stim = nengo.Node(stim_fn)
        d = nengo.Ensemble(1, 1, neuron_type=nengo.Direct())
        nengo.Connection(stim, d, synapse=None)
        d2 = nengo.Ensemble(1, 1, neuron_type=nengo.Direct())
        nengo.Connection(d, d2, function=lambda x: 2 * x, synapse=0.005)
        nengo.Connection(d, d2, function=lambda x: x**2, synapse=None)
        p = nengo.Probe(d2)
    sim = _run(net, dt, steps)
    cases["direct_chain"] = _floats(sim.data[p][:, 0])

    with nengo.Network(seed=0) as net:
        stim = nengo.Node(stim_fn)
        p = nengo.Probe(stim, sample_every=2 * dt)
    sim = _run(net, dt, steps)
    cases["sample_every"] = _floats(sim.data[p][:, 0])
    # Times (s) of the recorded rows, so the caller can see which steps were kept.
    extra["sample_every_t"] = _floats(sim.trange(sample_every=2 * dt))

    return {"cases": cases, **extra}


def _synapse(args):
    """The synapse described by `args['synapse']`: {"kind": "lowpass"|"alpha", "tau"} or
    {"kind": "linear", "num", "den", "analog"}."""
    spec = _get(args, "synapse")
    if not isinstance(spec, dict):
        raise InputError("key 'synapse' must be an object with a key 'kind'")
    kind = _get(spec, "kind")
    if kind in ("lowpass", "alpha"):
        tau = _number(spec, "tau", low=0.0)
        return nengo.Lowpass(tau) if kind == "lowpass" else nengo.Alpha(tau)
    if kind == "linear":
        num = _array(spec, "num", 1)
        den = _array(spec, "den", 1)
        analog = _get(spec, "analog")
        if not isinstance(analog, bool):
            raise InputError("key 'synapse.analog' must be true or false")
        return nengo.LinearFilter(num, den, analog=analog)
    raise InputError(f"key 'synapse.kind' = {kind!r} must be one of ['alpha', 'linear', 'lowpass']")


def cmd_synapse(args):
    """A signal through a synapse on a connection and on a probe, plus the discretised system."""
    dt = _number(args, "dt", low=0.0, low_open=True, high=0.1)
    signal = _array(args, "signal", 2)
    steps, d = signal.shape
    synapse = _synapse(args)

    def stim_fn(t):
        n = int(round(t / dt))
        return signal[n - 1] if 1 <= n <= steps else np.zeros(d)

    with nengo.Network(seed=0) as net:
        stim = nengo.Node(stim_fn, size_out=d)
        b = nengo.Node(size_in=d)
        nengo.Connection(stim, b, synapse=synapse)
        p_conn = nengo.Probe(b)
        p_probe = nengo.Probe(stim, synapse=synapse)
    sim = _run(net, dt, steps)
    A, B, C, D = synapse._get_ss(dt)
    X = np.zeros((A.shape[0], d))
    step = synapse.make_step((d,), (d,), dt, rng=None, state={"X": X})
    return {
        "conn": _floats(sim.data[p_conn]),
        "probe": _floats(sim.data[p_probe]),
        "step": type(step).__name__,
        "A": _floats(np.atleast_2d(A)),
        "B": _floats(np.ravel(B)),
        "C": _floats(np.ravel(C)),
        "D": _floats(np.ravel(D)),
    }


_FUNCTIONS = {
    "identity": lambda x: x,
    "square": lambda x: x**2,
}


def _channel_net(n_neurons, function, seed, direct, neuron_type=None):
    if direct:
        kw = {"neuron_type": nengo.Direct()}
    elif neuron_type is not None:
        kw = {"neuron_type": neuron_type}
    else:
        kw = {}
    with nengo.Network(seed=seed) as net:
        stim = nengo.Node(lambda t: np.sin(2 * np.pi * t))
        a = nengo.Ensemble(n_neurons, 1, **kw)
        nengo.Connection(stim, a)
        b = nengo.Ensemble(n_neurons, 1, **kw)
        nengo.Connection(a, b, function=function)
        p = nengo.Probe(b, synapse=0.01)
    return net, p


def cmd_channel_rmse(args):
    n_neurons = _number(args, "n_neurons", low=1, high=100_000, integer=True)
    fname = _get(args, "function")
    if fname not in _FUNCTIONS:
        raise InputError(f"key 'function' = {fname!r} must be one of {sorted(_FUNCTIONS)}")
    function = _FUNCTIONS[fname]
    seeds_raw = _get(args, "seeds")
    if not isinstance(seeds_raw, list) or not seeds_raw:
        raise InputError("key 'seeds' must be a non-empty list of integers")
    seeds = []
    for i, s in enumerate(seeds_raw):
        if isinstance(s, bool) or not isinstance(s, int) or not (0 <= s < 2**31 - 1):
            raise InputError(f"key 'seeds'[{i}] = {s!r} must be an integer in [0, 2147483646]")
        seeds.append(s)
    dt = _number(args, "dt", low=0.0, low_open=True, high=0.1)
    seconds = _number(args, "seconds", low=0.0, low_open=True, high=1000.0)
    t_skip = _number(args, "t_skip", low=0.0)
    neuron_type = _neuron_type(args["neuron_type"]) if "neuron_type" in args else None
    _precision(args)
    steps = int(round(seconds / dt))
    if steps < 1:
        raise InputError(f"key 'seconds' = {seconds!r} is shorter than one step (dt = {dt!r})")
    if t_skip > steps * dt:
        raise InputError(
            f"key 't_skip' = {t_skip!r} is outside the allowed range [0, {steps * dt!r}] "
            "(no step left to score)"
        )

    rmses = []
    for seed in seeds:
        out = []
        for direct in (False, True):
            net, p = _channel_net(n_neurons, function, seed, direct, neuron_type)
            sim = _run(net, dt, steps)
            out.append((sim.trange(), sim.data[p][:, 0]))
        (t, spiking), (_, ideal) = out
        keep = t >= t_skip - 1e-9 * dt
        err = spiking[keep] - ideal[keep]
        rmses.append(float(np.sqrt(np.mean(err**2))))
    r = np.array(rmses)
    std = float(np.std(r, ddof=1)) if r.size > 1 else 0.0
    return {"rmse": rmses, "mean": float(np.mean(r)), "std": std}


COMMANDS = {
    "gain_bias": cmd_gain_bias,
    "max_rates_intercepts": cmd_max_rates_intercepts,
    "lif_rates": cmd_lif_rates,
    "lif_trace": cmd_lif_trace,
    "relu": cmd_relu,
    "spiking_relu_trace": cmd_spiking_relu_trace,
    "neuron_curves": cmd_neuron_curves,
    "regular_spiking_trace": cmd_regular_spiking_trace,
    "decoders": cmd_decoders,
    "betaincinv": cmd_betaincinv,
    "delay_table": cmd_delay_table,
    "synapse": cmd_synapse,
    "channel_rmse": cmd_channel_rmse,
}


def _check_finite(obj, path="reply"):
    """Reject NaN/inf anywhere in the reply (JSON has no such numbers)."""
    if isinstance(obj, float):
        if not math.isfinite(obj):
            raise ValueError(f"non-finite value {obj!r} at {path}")
    elif isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _check_finite(v, f"{path}[{i}]")


def main():
    if nengo.__version__ != REQUIRED_NENGO:
        print(
            f"error: nengo {REQUIRED_NENGO} required, found {nengo.__version__}", file=sys.stderr
        )
        return 1
    try:
        raw = sys.stdin.read()
        try:
            req = json.loads(raw)
        except json.JSONDecodeError as e:
            raise InputError(f"stdin is not one JSON object: {e}")
        if not isinstance(req, dict):
            raise InputError(f"stdin must be a JSON object, got {type(req).__name__}")
        cmd = req.get("cmd")
        if cmd not in COMMANDS:
            raise InputError(f"key 'cmd' = {cmd!r} must be one of {sorted(COMMANDS)}")
        reply = COMMANDS[cmd](req)
        _check_finite(reply)
        text = json.dumps(reply, allow_nan=False)
    except InputError as e:
        print(f"error: bad input: {e}", file=sys.stderr)
        return 1
    except Exception as e:  # noqa: BLE001 - any Nengo/numpy failure is reported, exit 1
        print(f"error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    _REAL_STDOUT.write(text + "\n")
    _REAL_STDOUT.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
