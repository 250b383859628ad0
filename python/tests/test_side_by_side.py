"""`scpg.Simulator` side by side with `nengo.Simulator`: the same network, the same seed, run by
both at test time.

Two kinds of checks:

- **Exact agreement where it must hold.** scpg draws every random quantity with Nengo's own
  distributions and seeds (python/scpg/_translate.py) and computes the rest in Rust, so the
  built ensembles must equal Nengo's (encoders, max rates, intercepts and eval points to
  rounding; gain and bias, computed in Rust from the same formulas, to ~1e-12 relative) and the
  decoders must equal Nengo's LstsqL2 solution to ~1e-6 relative (a different but equally
  exact Cholesky solve in double precision).
- **Behaviour, with tolerances.** Decoded signals of a communication channel, an integrator,
  an oscillator and the paper CPG (`scpg.networks.paper_cpg`). The tolerances (10 % on an
  RMSE, 3 % on a frequency, 10 % on an amplitude) are those of the brief: they accept any
  simulation of the same neurons with the same synapses and timing, including one whose spike
  trains part from Nengo's after a rounding difference flips one spike (Nengo itself gives
  other spikes with another BLAS thread count). Measured so far, scpg's values equal Nengo's
  to 4 digits or more (the spikes are the same). What these tolerances cannot do alone is tell
  one seed's neurons from another's: across network seeds the channel RMSE moved by 0-10 %
  (0.0172, 0.0190, 0.0172 for seeds 11-13), the oscillator frequency by 0.1 % and amplitude by
  2.5 %, the CPG frequency by 0.8-6 %. That is the job of the exact checks, which fail on
  any other draw.

The "ideal" of the channel and the integrator is a Direct-mode copy of the same path in the
same network, run by Nengo: the exact functions on Nengo's schedule (same synapses, same
one-step delays), so an RMSE against it measures only the neural error.

Runtime: 60-80 s on 2 shared cores, most of it the paper CPG under nengo.Simulator.
OpenBLAS is limited to one thread (`scpg.bench.limit_blas_threads`): on a loaded 2-core machine
its multi-threaded solves are several times slower, and the thread count does not matter to
the checks.
"""

import os

import numpy as np
import pytest

os.environ.setdefault("SCPG_NO_DECODER_CACHE", "1")  # cold builds: nothing read from disk

import nengo  # noqa: E402

import scpg  # noqa: E402
from scpg import networks  # noqa: E402
from scpg.bench import limit_blas_threads  # noqa: E402

limit_blas_threads(1)
nengo.rc.set("decoder_cache", "enabled", "False")

DT = 0.001


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


def _run_both(net, seconds, probes):
    """Builds and runs `net` on both simulators; returns ({name: {probe: data}}, {name: sim})
    (the simulators closed, their `data` still readable)."""
    out, sims = {}, {}
    for name, sim_cls in (("nengo", nengo.Simulator), ("scpg", scpg.Simulator)):
        with sim_cls(net, dt=DT, progress_bar=False) as sim:
            sim.run(seconds)
        out[name] = {p: np.array(sim.data[p]) for p in probes}
        out[name]["t"] = sim.trange()
        sims[name] = sim
    return out, sims


def _assert_ensembles_equal(sim_n, sim_s, ensembles):
    """Built ensemble parameters of scpg equal Nengo's (see the module docstring)."""
    for ens in ensembles:
        bn, bs = sim_n.data[ens], sim_s.data[ens]
        # drawn in Python by Nengo's distributions: equal to rounding (encoders are normalised
        # and eval points scaled by the radius in Rust, one rounding each)
        for attr in ("encoders", "eval_points", "max_rates", "intercepts"):
            a, b = np.asarray(getattr(bn, attr)), np.asarray(getattr(bs, attr))
            assert a.shape == b.shape, f"{ens} {attr}: shape {b.shape}, Nengo {a.shape}"
            np.testing.assert_allclose(b, a, rtol=1e-14, atol=1e-15,
                                       err_msg=f"{ens} {attr}")
        # computed in Rust from max_rates and intercepts (LIF gain_bias: exp, divisions)
        for attr in ("gain", "bias"):
            a, b = np.asarray(getattr(bn, attr)), np.asarray(getattr(bs, attr))
            scale = np.max(np.abs(a))
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * scale,
                                       err_msg=f"{ens} {attr}")
        np.testing.assert_allclose(bs.scaled_encoders, bn.scaled_encoders, rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(bn.scaled_encoders)),
                                   err_msg=f"{ens} scaled_encoders")


def _assert_decoders_close(sim_n, sim_s, connections, rel=1e-6):
    """Decoders (`sim.data[conn].weights`) within `rel` of Nengo's largest |decoder|."""
    worst = 0.0
    for conn in connections:
        wn = np.asarray(sim_n.data[conn].weights)
        ws = np.asarray(sim_s.data[conn].weights)
        assert ws.shape == wn.shape, f"{conn}: weights {ws.shape}, Nengo {wn.shape}"
        err = np.max(np.abs(ws - wn)) / np.max(np.abs(wn))
        worst = max(worst, err)
        assert err <= rel, f"{conn}: decoders differ by {err:.3e} of the largest (limit {rel})"
    return worst


# ------------------------------------------------------------------ (a) communication channel
@pytest.fixture(scope="module")
def channel():
    """A 1-D channel of 100 LIF neurons fed a 1 Hz sine, a decoded square from it into a
    second ensemble, and Direct-mode copies of both (the ideal)."""
    with nengo.Network(seed=11) as net:
        u = nengo.Node(lambda t: np.sin(2 * np.pi * t))
        a = nengo.Ensemble(100, 1, label="a")
        b = nengo.Ensemble(100, 1, label="b")
        a_id = nengo.Ensemble(1, 1, neuron_type=nengo.Direct())
        b_id = nengo.Ensemble(1, 1, neuron_type=nengo.Direct())
        nengo.Connection(u, a)
        nengo.Connection(u, a_id)
        sq = nengo.Connection(a, b, function=np.square)
        nengo.Connection(a_id, b_id, function=np.square)
        probes = dict(
            a=nengo.Probe(a, synapse=0.01),
            b=nengo.Probe(b, synapse=0.01),
            a_id=nengo.Probe(a_id, synapse=0.01),
            b_id=nengo.Probe(b_id, synapse=0.01),
        )
    data, sims = _run_both(net, 2.0, list(probes.values()))
    return dict(net=net, ens=[a, b], conn=sq, probes=probes, data=data, sims=sims)


def test_channel_ensembles_and_decoders_equal_nengo(channel):
    """Encoders, rates, intercepts, eval points, gains and biases equal Nengo's; the decoders
    of the channel (identity) and of the square within 1e-6 relative."""
    sn, ss = channel["sims"]["nengo"], channel["sims"]["scpg"]
    _assert_ensembles_equal(sn, ss, channel["ens"])
    conns = [c for c in channel["net"].all_connections
             if isinstance(c.pre_obj, nengo.Ensemble)
             and not isinstance(c.pre_obj.neuron_type, nengo.Direct)]
    assert len(conns) == 1
    _assert_decoders_close(sn, ss, conns)


def test_channel_rmse_within_10_percent_of_nengo(channel):
    """Decoded RMSE of the channel (a) and of the decoded square (b) against the Direct-mode
    ideal over t > 0.1 s: scpg's within 10 % of Nengo's. The Direct-mode paths must agree
    between the simulators to rounding (same schedule)."""
    p, d = channel["probes"], channel["data"]
    t = d["nengo"]["t"]
    np.testing.assert_array_equal(d["scpg"]["t"], t)
    m = t > 0.1
    for ideal in ("a_id", "b_id"):
        np.testing.assert_allclose(d["scpg"][p[ideal]], d["nengo"][p[ideal]], atol=1e-12)
    for sig, ideal in (("a", "a_id"), ("b", "b_id")):
        ref = d["nengo"][p[ideal]][m]
        rmse = {k: _rms(d[k][p[sig]][m] - ref) for k in ("nengo", "scpg")}
        print(f"channel {sig}: RMSE nengo {rmse['nengo']:.5f}, scpg {rmse['scpg']:.5f}")
        assert rmse["nengo"] < 0.1, f"Nengo's channel {sig} does not work: {rmse}"
        assert abs(rmse["scpg"] - rmse["nengo"]) <= 0.1 * rmse["nengo"], (sig, rmse)


# ------------------------------------------------------------------ (b) integrator
def test_integrator_rmse_within_10_percent_of_nengo():
    """An NEF integrator (200 LIF neurons, recurrent Lowpass(0.1 s), input scaled by 0.1 s)
    fed a step of 1 for 0.2 ≤ t < 0.7 s: a ramp to 0.5, then a hold for 0.8 s. RMSE against the
    ideal (the Direct-mode integrator, which must itself follow the ramp/hold within 0.02)
    over the whole 1.5 s: scpg's within 10 % of Nengo's (the drift during the hold comes from
    the decoders' error, equal in both)."""
    tau = 0.1
    with nengo.Network(seed=5) as net:
        u = nengo.Node(lambda t: 1.0 if 0.2 <= t < 0.7 else 0.0)
        ens = nengo.Ensemble(200, 1, label="integrator")
        ideal = nengo.Ensemble(1, 1, neuron_type=nengo.Direct())
        for e in (ens, ideal):
            nengo.Connection(u, e, transform=tau, synapse=tau)
            nengo.Connection(e, e, synapse=tau)
        p = nengo.Probe(ens, synapse=0.01)
        p_id = nengo.Probe(ideal, synapse=0.01)
    data, sims = _run_both(net, 1.5, [p, p_id])
    t = data["nengo"]["t"]
    ramp = np.clip(t - 0.2, 0.0, 0.5)
    ref = data["nengo"][p_id][:, 0]
    assert np.max(np.abs(ref - ramp)) < 0.02, "the Direct-mode ideal is not the ramp/hold"
    np.testing.assert_allclose(data["scpg"][p_id][:, 0], ref, atol=1e-12)
    rmse = {k: _rms(data[k][p][:, 0] - ref) for k in ("nengo", "scpg")}
    print(f"integrator: RMSE nengo {rmse['nengo']:.5f}, scpg {rmse['scpg']:.5f}")
    assert rmse["nengo"] < 0.1, rmse
    assert abs(rmse["scpg"] - rmse["nengo"]) <= 0.1 * rmse["nengo"], rmse
    _assert_ensembles_equal(sims["nengo"], sims["scpg"], [ens])
    _assert_decoders_close(sims["nengo"], sims["scpg"],
                           [c for c in net.all_connections if c.pre_obj is ens])


# ------------------------------------------------------------------ (c) oscillator
def test_oscillator_frequency_within_3_percent_and_amplitude_within_10_percent():
    """A 2-D linear oscillator (300 LIF neurons, recurrent rotation by ω·τ with ω = 2π·1.5
    rad/s through Lowpass(0.1 s), kicked by [1, 0] for t ≤ 0.1 s), 4 s. Over t ≥ 1 s, the
    frequency of x (metrics.rs method) within 3 % of Nengo's and its fitted amplitude within
    10 %. The neural frequency is not ω/2π (decoding error and the synapse's zero-order hold
    move it), and its amplitude is set by saturation near the radius: both depend on the
    neurons, which must be Nengo's."""
    tau, omega = 0.1, 2 * np.pi * 1.5
    with nengo.Network(seed=7) as net:
        kick = nengo.Node(lambda t: [1.0, 0.0] if t <= 0.1 else [0.0, 0.0])
        osc = nengo.Ensemble(300, 2, label="oscillator")
        nengo.Connection(kick, osc)
        nengo.Connection(osc, osc, transform=[[1.0, -omega * tau], [omega * tau, 1.0]],
                         synapse=tau)
        p = nengo.Probe(osc, synapse=0.01)
    data, sims = _run_both(net, 4.0, [p])
    t = data["nengo"]["t"]
    m = t >= 1.0
    res = {}
    for k in ("nengo", "scpg"):
        x = data[k][p][m, 0]
        f = networks.dominant_frequency_hz(x, DT)
        fit = networks.fit_sine(x, DT, float(t[m][0]), f)
        res[k] = (f, fit["amplitude"])
    print(f"oscillator: nengo {res['nengo'][0]:.4f} Hz amplitude {res['nengo'][1]:.4f}; "
          f"scpg {res['scpg'][0]:.4f} Hz amplitude {res['scpg'][1]:.4f}")
    assert 0.5 < res["nengo"][0] < 3.0 and res["nengo"][1] > 0.3, f"no oscillation: {res}"
    assert abs(res["scpg"][0] / res["nengo"][0] - 1) <= 0.03, res
    assert abs(res["scpg"][1] / res["nengo"][1] - 1) <= 0.10, res
    _assert_ensembles_equal(sims["nengo"], sims["scpg"], [osc])
    _assert_decoders_close(sims["nengo"], sims["scpg"], [c for c in net.all_connections
                                                          if c.pre_obj is osc])


# ------------------------------------------------------------------ (d) the paper CPG
CPG_NEURONS = 400  # seed 0, 3 s: every joint oscillates (at 300 joint 7 barely moves, 200 none)
CPG_SECONDS = 3.0
CPG_FROM_S = 1.0


@pytest.fixture(scope="module")
def cpg_runs():
    """The paper CPG of `scpg.networks.paper_cpg` at 400 neurons per ensemble, 3 s, on both."""
    h = networks.paper_cpg(CPG_NEURONS, seed=0, dt=DT)
    sims, metrics = {}, {}
    for name, sim_cls in (("nengo", nengo.Simulator), ("scpg", scpg.Simulator)):
        with sim_cls(h.network, dt=DT, progress_bar=False) as sim:
            sim.run(CPG_SECONDS)
        sims[name] = sim
        metrics[name] = networks.frequency_and_phase(sim, h, t_from=CPG_FROM_S)
    return dict(handles=h, sims=sims, metrics=metrics)


def test_paper_cpg_frequency_within_3_percent_of_nengo(cpg_runs):
    """The CPG's gait frequency (mean over the 8 joints of Ψ_k's dominant frequency, over
    1 ≤ t < 3 s) within 3 % of Nengo's, every joint oscillating in both (amplitude ≥ 0.02 rad)
    and the wave number within 0.05 of Nengo's. At 400 neurons per ensemble the gait is far
    from the ODE's (0.9 Hz, 0.25 rad, one wave): what it is depends on the neurons, so only a
    simulation of Nengo's neurons gets Nengo's."""
    mn, ms = cpg_runs["metrics"]["nengo"], cpg_runs["metrics"]["scpg"]
    print(f"paper CPG {CPG_NEURONS}/ensemble: nengo {mn['frequency_hz']:.5f} Hz, "
          f"wave {mn['wave_number']:.4f}; scpg {ms['frequency_hz']:.5f} Hz, "
          f"wave {ms['wave_number']:.4f}")
    assert min(mn["psi_amplitude_rad"]) >= networks.MIN_GAIT_AMPLITUDE_RAD, mn
    assert min(ms["psi_amplitude_rad"]) >= networks.MIN_GAIT_AMPLITUDE_RAD, ms
    assert abs(ms["frequency_hz"] / mn["frequency_hz"] - 1) <= 0.03
    assert abs(ms["wave_number"] - mn["wave_number"]) <= 0.05


def test_paper_cpg_ensembles_and_decoders_equal_nengo(cpg_runs):
    """All 38 neural ensembles of the CPG equal Nengo's; all 120 decoded connections
    (recurrences, oscillator → coupling feeds, coupling terms) within 1e-6 relative."""
    h, sims = cpg_runs["handles"], cpg_runs["sims"]
    ens = h.oscillators + h.couplings
    assert len(ens) == 38
    _assert_ensembles_equal(sims["nengo"], sims["scpg"], ens)
    decoded = [c for c in h.network.all_connections
               if isinstance(c.pre_obj, nengo.Ensemble)
               and not isinstance(c.pre_obj.neuron_type, nengo.Direct)]
    assert len(decoded) == 16 + 2 * 22 + 2 * 22
    worst = _assert_decoders_close(sims["nengo"], sims["scpg"], decoded)
    print(f"paper CPG decoders: largest relative difference {worst:.3e}")


def test_paper_cpg_direct_mode_matches_the_ode():
    """The network itself (not the backend): in Direct mode on scpg, 8 s, its gait over
    4 ≤ t < 8 s is the ODE's (docs/cpg.md §7): ν(3) = 0.9 Hz times the zero-order-hold factor
    (1 − e^(−dt/τ))/(dt/τ) of the 0.1 s recurrence (−0.50 %): 0.89551 Hz within 0.1 %;
    Ψ amplitude 2αR(3) = 0.2502 rad within 1 %; one wave along the body (neighbour lag π/4)
    within 1 %. Direct-mode agreement with Nengo is checked by the Rust suite
    (Direct schedule) and the Direct ideals above; this run uses scpg only, for speed."""
    h = networks.paper_cpg(1, seed=0, neuron_type=nengo.Direct(), dt=DT)
    with scpg.Simulator(h.network, dt=DT, progress_bar=False) as sim:
        sim.run(8.0)
    m = networks.frequency_and_phase(sim, h, t_from=4.0)
    zoh = (1 - np.exp(-DT / networks.RECURRENT_TAU_S)) / (DT / networks.RECURRENT_TAU_S)
    f_expect = 0.9 * zoh
    print(f"paper CPG Direct: {m['frequency_hz']:.6f} Hz (expect {f_expect:.6f}), "
          f"amplitudes {np.round(m['psi_amplitude_rad'], 4)}, wave {m['wave_number']:.4f}")
    assert abs(m["frequency_hz"] / f_expect - 1) < 1e-3
    r3 = networks.amplitude(3.0)
    np.testing.assert_allclose(m["psi_amplitude_rad"], 2 * networks.ALPHA * r3, rtol=0.01)
    assert abs(m["wave_number"] - 1.0) < 0.01


def test_random_initial_state_is_rusts():
    """`random_initial_state` is `InitialState::Random { seed: 0, radius: 0.5 }` of the Rust
    code (values printed by rand_chacha 0.9's ChaCha8Rng::seed_from_u64(0) and rand 0.9's
    `random::<f64>()`: the first four draws, to the last bit)."""
    rng = networks.ChaCha8(0)
    got = [rng.random() for _ in range(4)]
    assert got == [0.7090754154265618, 0.46592172228961015, 0.6991432426747317,
                   0.0601711656341718]
    x0 = networks.random_initial_state(16, 0, 0.5)
    assert x0.shape == (16, 2)
    assert np.all(np.hypot(x0[:, 0], x0[:, 1]) <= 0.5)
    r = 0.5 * np.sqrt(0.7090754154265618)
    th = 2 * np.pi * 0.46592172228961015
    np.testing.assert_allclose(x0[0], [r * np.cos(th), r * np.sin(th)], rtol=0, atol=0)
