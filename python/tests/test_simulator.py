"""scpg.Simulator as a Nengo backend: its API against nengo.Simulator's, its errors, Ctrl-C, the
thread count, and the chip backends."""

import signal
import subprocess
import sys
import textwrap
import time

import nengo
import numpy as np
import pytest
from nengo.exceptions import BuildError, SimulationError, SimulatorClosed, ValidationError

import scpg


def channel(seed=3, n=80, function=None, synapse=0.01):
    with nengo.Network(seed=seed) as net:
        stim = nengo.Node(lambda t: np.sin(2 * np.pi * t))
        a = nengo.Ensemble(n, 1, label="a")
        b = nengo.Ensemble(n, 1, label="b")
        nengo.Connection(stim, a)
        conn = nengo.Connection(a, b, function=function)
        probes = {
            "a": nengo.Probe(a, synapse=synapse),
            "b": nengo.Probe(b, synapse=synapse),
            "spikes": nengo.Probe(a.neurons),
            "voltage": nengo.Probe(a.neurons, "voltage", sample_every=0.005),
            "stim": nengo.Probe(stim),
        }
    return net, conn, probes


def test_same_results_and_shapes_as_nengo():
    """Same seeds -> the same ensembles (Nengo's draws); the same network statistics; arrays
    with Nengo's shapes and sampling."""
    net, conn, p = channel()
    with nengo.Simulator(net, progress_bar=False) as ref:
        ref.run(0.5)
    with scpg.Simulator(net, progress_bar=False) as sim:
        sim.run(0.5)
    assert sim.n_steps == ref.n_steps == 500
    assert np.isclose(sim.time, ref.time)
    np.testing.assert_array_equal(sim.trange(), ref.trange())
    np.testing.assert_array_equal(sim.trange(sample_every=0.005), ref.trange(sample_every=0.005))
    for k in p:
        assert sim.data[p[k]].shape == ref.data[p[k]].shape, k
        assert not sim.data[p[k]].flags.writeable
    np.testing.assert_array_equal(sim.data[p["stim"]], ref.data[p["stim"]])
    a = [s.data[conn.pre_obj] for s in (sim, ref)]
    np.testing.assert_array_equal(a[0].encoders, a[1].encoders)
    np.testing.assert_array_equal(a[0].eval_points, a[1].eval_points)
    np.testing.assert_array_equal(a[0].max_rates, a[1].max_rates)
    np.testing.assert_array_equal(a[0].intercepts, a[1].intercepts)
    np.testing.assert_allclose(a[0].gain, a[1].gain, rtol=1e-12)
    np.testing.assert_allclose(a[0].bias, a[1].bias, rtol=1e-12)
    w = [s.data[conn].weights for s in (sim, ref)]
    assert w[0].shape == w[1].shape == (1, 80)
    np.testing.assert_allclose(w[0], w[1], rtol=1e-6, atol=1e-9 * np.abs(w[1]).max())
    # the same spikes: the same neurons, inputs and LIF arithmetic
    spikes = [s.data[p["spikes"]].sum() for s in (sim, ref)]
    assert abs(spikes[0] - spikes[1]) <= 1e-6 * spikes[1]


def test_nengo_precision_32_runs_the_float32_mode():
    """nengo.rc precision.bits = 32 selects nef's float32 mode (nef::Precision::F32): side by side
    with nengo.Simulator at 32 bits (the same neurons: Nengo's draws) the spike counts agree
    within 0.2 % and the decoded output within 1e-3 RMS (measured: equal counts, 1.2e-7; one
    spike a step early or late would give ~ 4e-4); the recorded values are float32
    numbers, and they differ from the 64-bit run."""
    net, _, p = channel(n=300)
    old = nengo.rc.get("precision", "bits")
    try:
        nengo.rc.set("precision", "bits", "32")
        with nengo.Simulator(net, progress_bar=False) as ref:
            ref.run(0.5)
        with scpg.Simulator(net, progress_bar=False) as sim32:
            sim32.run(0.5)
    finally:
        nengo.rc.set("precision", "bits", old)
    with scpg.Simulator(net, progress_bar=False) as sim64:
        sim64.run(0.5)
    b32, b64, want = sim32.data[p["b"]], sim64.data[p["b"]], ref.data[p["b"]]
    assert want.dtype == np.float32
    np.testing.assert_array_equal(b32, b32.astype(np.float32).astype(np.float64))
    assert not np.array_equal(b32, b64)
    spikes = [sim32.data[p["spikes"]].sum(), ref.data[p["spikes"]].sum()]
    assert abs(spikes[0] - spikes[1]) <= 2e-3 * spikes[1], spikes
    rms = float(np.sqrt(np.mean((b32 - want) ** 2)))
    print(f"float32: spikes {spikes}, decoded RMS difference to Nengo {rms:.2e}")
    assert rms < 1e-3, rms


def test_reset_replays_and_closed_raises():
    net, _, p = channel()
    sim = scpg.Simulator(net, progress_bar=False)
    sim.run(0.2)
    first = sim.data[p["b"]].copy()
    sim.reset()
    assert sim.n_steps == 0 and sim.data[p["b"]].shape == (0, 1)
    sim.run(0.2)
    np.testing.assert_array_equal(sim.data[p["b"]], first)
    sim.close()
    for call in (lambda: sim.run(0.1), sim.step, sim.reset):
        with pytest.raises(SimulatorClosed):
            call()


def test_threads_give_the_same_bits():
    net, _, p = channel(n=300)
    out = []
    for threads in (1, 2):
        with scpg.Simulator(net, progress_bar=False, threads=threads) as sim:
            sim.run(0.3)
            out.append(sim.data[p["b"]].copy())
    np.testing.assert_array_equal(out[0], out[1])


def test_unsupported_objects_name_object_parameter_and_value():
    with nengo.Network() as net:
        nengo.Ensemble(10, 1, neuron_type=nengo.Izhikevich(), label="izh")
    with pytest.raises(scpg.UnsupportedError, match=r"izh.*neuron_type.*Izhikevich"):
        scpg.Simulator(net)
    with nengo.Network() as net:
        a = nengo.Ensemble(10, 1)
        nengo.Connection(a, a, learning_rule_type=nengo.PES())
    with pytest.raises(scpg.UnsupportedError, match="learning_rule_type.*PES"):
        scpg.Simulator(net)
    with nengo.Network() as net:
        a = nengo.Ensemble(10, 1)
        nengo.Probe(a, synapse=nengo.synapses.Triangle(0.01))
    with pytest.raises(scpg.UnsupportedError, match="synapse.*Triangle"):
        scpg.Simulator(net)


def test_bad_values_are_clear_errors():
    with nengo.Network() as net:
        nengo.Ensemble(10, 1, intercepts=nengo.dists.Choice([1.5]))
    with pytest.raises(BuildError, match=r"intercepts\[0\]"):
        scpg.Simulator(net)
    with pytest.raises(ValidationError, match="dt"):
        scpg.Simulator(nengo.Network(), dt=-1)
    with pytest.raises(ValidationError, match="threads"):
        scpg.Simulator(nengo.Network(), threads=0)
    with pytest.raises(ValidationError, match="backend"):
        scpg.Simulator(nengo.Network(), backend="gpu")


def test_node_exceptions_and_bad_outputs_propagate():
    class Boom(Exception):
        pass

    def f(t):
        if t > 0.005:
            raise Boom("at t > 5 ms")
        return [t]

    with nengo.Network() as net:
        n = nengo.Node(f)
        nengo.Probe(n)
    with scpg.Simulator(net, progress_bar=False) as sim:
        with pytest.raises(Boom):
            sim.run(0.1)
        assert sim.n_steps == 5  # the failed step is not counted
    with nengo.Network() as net:
        n = nengo.Node(lambda t: [np.nan])
        e = nengo.Ensemble(10, 1)
        nengo.Connection(n, e)
    with scpg.Simulator(net, progress_bar=False) as sim:
        with pytest.raises(SimulationError, match="NaN|nan|finite"):
            sim.run(0.01)


def test_ctrl_c_raises_keyboard_interrupt():
    """SIGINT during a long run: KeyboardInterrupt comes out of run() promptly, the simulator
    keeps what it recorded, and can go on."""
    code = textwrap.dedent(
        """
        import sys, nengo, numpy as np, scpg
        with nengo.Network(seed=0) as net:
            a = nengo.Ensemble(2000, 4)
            nengo.Connection(a, a, synapse=0.1)
            p = nengo.Probe(a)
        sim = scpg.Simulator(net, progress_bar=False, threads=1)
        print("ready", flush=True)
        try:
            sim.run(600.0)
        except KeyboardInterrupt:
            n = sim.n_steps
            assert sim.data[p].shape == (n, 4), (sim.data[p].shape, n)
            sim.run_steps(3)
            assert sim.n_steps == n + 3
            print("interrupted", n, flush=True)
            sys.exit(7)
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(1.0)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 7, err
    assert out.startswith("interrupted")
    assert int(out.split()[1]) > 0
    assert time.monotonic() - t0 < 5.0


@pytest.mark.parametrize("backend", ["loihi", "spinnaker"])
def test_chip_backends_run_a_channel(backend):
    """The chip models run the same network: a communication channel decodes its input about as
    well as on the CPU (within 0.1 RMSE of the CPU's, and below 0.2), and report energy."""
    net, _, p = channel(seed=1, n=100, synapse=0.02)
    errs = {}
    for b in ("cpu", backend):
        with scpg.Simulator(net, progress_bar=False, backend=b) as sim:
            sim.run(1.0)
            t = sim.trange()
            errs[b] = np.sqrt(np.mean((sim.data[p["a"]][:, 0] - np.sin(2 * np.pi * t)) ** 2))
            report = sim.backend_report
    assert report is not None and report["backend"] == backend
    assert errs[backend] < 0.2 and errs[backend] < errs["cpu"] + 0.1, errs


def test_progress_bar_false_and_builtin_stats():
    net, _, _ = channel()
    with scpg.Simulator(net, progress_bar=False) as sim:
        sim.run_steps(10)
        stats = sim.build_stats
    assert stats["total_s"] > 0 and stats["cache_hits"] + stats["cache_misses"] >= 1
