"""The paper CPG (docs/cpg.md §1, §2, §5, §6) written in plain Nengo, and its gait metrics.

`paper_cpg` returns a `nengo.Network` that is the network `cpg::build_network` builds for the
``paper`` preset at its default parameters (crates/cpg/src/network.rs, params.rs), with the
inputs the Rust benchmark ``bench_paper`` feeds it (crates/cpg/examples/bench_paper.rs,
crates/cpg/src/spiking.rs): any `nengo.Simulator`-like backend (`nengo.Simulator`,
`scpg.Simulator`) can run it. `frequency_and_phase` computes the gait frequency and the phase
lags from its probes with the method of crates/cpg/src/metrics.rs (`gait_report`).

What it mirrors, object by object, in the order Rust adds them
------------------------------------------------------------------
- ``drive_in``: a Node of [d_left, d_right] (unitless drives; constant, or a function of t).
  Rust has an External node set every step to the same values; bench_paper sets (3, 3).
- ``perturbation_in``: a Node of 4 values per oscillator, zero by default (bench_paper has no
  perturbation, and the ``paper`` preset has no kick, so Rust leaves its External node at 0).
- ``init_in``: a Node of 2 values per oscillator, the start-up pulse (x0, y0)/T for the first
  T = 20 ms (``INIT_WINDOW_S``; steps 0..19 at dt = 1 ms, i.e. Nengo times dt..T), then 0.
  (x0, y0) are bench_paper's initial state, ``InitialState::Random {seed, radius: 0.5}``:
  area-uniform in the disc, drawn from ChaCha8 seeded with the seed; `random_initial_state`
  reproduces those draws bit for bit (a ChaCha8 of rand_chacha 0.9 written in Python; the
  cos/sin that follow may differ from Rust's in the last bit).
- ``drive_left``, ``drive_right``: 1-D Direct ensembles fed ``drive_in[0]`` / ``drive_in[1]``
  through 5 ms (Rust's Direct drive populations).
- per oscillator i (16): ``osc{i}``, a 4-D LIF ensemble of `neurons_per_ensemble` neurons,
  radius 1, holding v = [x, y, ω̄/s_ω, R/s_R] with s_ω = 14 rad/s, s_R = 1; connections
  drive → v[2] = 2πν(d)/s_ω (5 ms), drive → v[3] = R(d)/s_R (5 ms) from the drive of its side
  (even = left), the recurrence v → v[:2] decoding τ·f(v) + [x, y] through Lowpass(τ = 0.1 s)
  with f = paper eqs. 5–6 (a = 30), ``perturbation_in[4i:4i+4]`` → v with transform
  diag(τ, τ, 1/s_ω, 1/s_R) (5 ms), and ``init_in[2i:2i+2]`` → v[:2] with transform τ through
  Lowpass(τ).
- per neighbouring pair (22, `coupling_pairs` order): ``coupling{lo}_{up}``, a 4-D LIF ensemble,
  radius 1, fed osc_lo[:2] → c[:2] and osc_up[:2] → c[2:] (5 ms), decoding the coupling term
  (w/s_ω)(1/max(r_recv, 1e-5))[(x_r y_s − x_s y_r) cos Φ − (x_r x_s + y_r y_s) sin Φ] of each end
  into dim 2 of that oscillator (5 ms); w = 10, Φ = ∓2π/8 intersegmental, π contralateral.
- one decoded probe per oscillator, Lowpass(5 ms) (Rust: decoded, 5 ms, latest row only).

Every ensemble takes Nengo's defaults, as Rust's do: LIF(tau_rc 20 ms, tau_ref 2 ms), max rates
U(200, 400) Hz, intercepts U(−1, 0.9), ScatteredHypersphere encoders and eval points, LstsqL2
(reg 0.1) decoders. Outputs, as in spiking.rs: x̂_i = r_i + x_i, Ψ_k = α(x̂_{2k+1} − x̂_{2k}) with
α = 0.32 (rad), no further filter.

Known differences from the Rust network
---------------------------------------
- **The neurons.** Nengo draws each object's encoders, rates, intercepts, eval points and
  initial voltages from NumPy `RandomState` streams seeded by `nengo.Network(seed=...)`;
  ``nef`` draws them from ChaCha streams of its own master seed. The same seed number gives
  different neurons, so spike trains and decoders differ; the distributions are the same, so
  the statistics (frequency, amplitude, lags) should agree in distribution over seeds, not
  run by run: a small CPG's gait moves by several % from one draw to the next (400 neurons per
  ensemble, seeds 0-2: 0.844, 0.850, 0.896 Hz). Run under `scpg.Simulator`, this network gets
  Nengo's draws (scpg translates them), not bench_paper's.
- **Functions are Python.** The drive maps, recurrences and coupling terms are Python
  functions: evaluated at the eval points for the decoders, and, for the Direct drive
  populations' 32 connections, called every step (from Rust, with the GIL, under
  `scpg.Simulator`), where bench_paper calls Rust closures.
- **Inputs.** Nodes instead of External nodes: the same values at the same steps. Rust sets
  the drive every step (closed loop); here it is a constant Node unless `drive` is callable.
- **Direct ensembles** need at least one "neuron" in Nengo (n_neurons = 1, unused); Rust's
  have none. Nengo also samples eval points for them; nothing downstream uses those.
- **Probes** keep every row (Rust keeps only the latest; the model records each step's row).

Units: time in s, frequencies in Hz, angular rates in rad/s, phases and Ψ in rad.
"""

from dataclasses import dataclass, field

import numpy as np

import nengo

TAU = 2.0 * np.pi

# ---- the `paper` preset at its defaults (crates/cpg/src/params.rs, network.rs)
C_NU1 = 0.2  # Hz per unit drive
C_NU0 = 0.3  # Hz
C_R1 = 0.065  # amplitude per unit drive
C_R0 = 0.196  # amplitude
D_LOW, D_HIGH = 1.0, 5.0  # oscillating drive range (unitless)
COUPLING_WEIGHT = 10.0  # w on every edge (rad/s per unit amplitude)
CONVERGENCE = 30.0  # a in a(R² − r²)
ALPHA = 0.32  # output gain of Ψ (rad per state unit)
OMEGA_SCALE = 14.0  # s_ω: ω̄ (rad/s) is represented as ω̄/s_ω (PAPER_OMEGA_SCALE)
AMPLITUDE_SCALE = 1.0  # s_R (PAPER_AMPLITUDE_SCALE)
R_FLOOR = 1e-5  # floor on r in the coupling term's 1/r (state units)
RECURRENT_TAU_S = 0.1  # recurrent synapse of the oscillators (s)
SYNAPSE_TAU_S = 0.005  # drive, coupling, perturbation and probe synapses (s)
OSCILLATOR_RADIUS = 1.0
COUPLING_RADIUS = 1.0
INIT_WINDOW_S = 0.02  # length of the start-up pulse (s)
INITIAL_RADIUS = 0.5  # bench_paper's InitialState::Random radius (state units)

# ---- gait thresholds (crates/cpg/src/metrics.rs, docs/cpg.md §8)
MIN_GAIT_AMPLITUDE_RAD = 0.02
MIN_GAIT_FIT_SHARE = 0.5


def nu_hz(d):
    """Intrinsic frequency ν(d) (Hz), 0 outside [d_low, d_high] (paper eq. 8)."""
    return C_NU1 * d + C_NU0 if D_LOW <= d <= D_HIGH else 0.0


def amplitude(d):
    """Target amplitude R(d) (state units), 0 outside [d_low, d_high] (paper eq. 9)."""
    return C_R1 * d + C_R0 if D_LOW <= d <= D_HIGH else 0.0


def coupling_pairs(n_segments=8):
    """Neighbouring pairs as (lower, upper, Φ_lower←upper, Φ_upper←lower) (rad), in the order
    of `CpgParams::coupling_pairs`: for each oscillator i, (i, i + 2) then, for even i,
    (i, i + 1)."""
    lag = 2.0 * np.pi / max(n_segments, 1)
    n = 2 * n_segments
    pairs = []
    for i in range(n):
        if i + 2 < n:
            pairs.append((i, i + 2, -lag, lag))
        if i % 2 == 0:
            pairs.append((i, i + 1, np.pi, np.pi))
    return pairs


# ------------------------------------------------------------------ ChaCha8 (rand_chacha 0.9)
_M32 = 0xFFFFFFFF


def _rotl(v, c):
    return ((v << c) & _M32) | (v >> (32 - c))


def _chacha8_block(key, counter):
    """One 16-word ChaCha block with 8 rounds: key (8 words), 64-bit block counter, stream 0."""
    s = [0x61707865, 0x3320646E, 0x79622D32, 0x6B206574, *key]
    s += [counter & _M32, counter >> 32, 0, 0]
    x = list(s)

    def qr(a, b, c, d):
        x[a] = (x[a] + x[b]) & _M32
        x[d] = _rotl(x[d] ^ x[a], 16)
        x[c] = (x[c] + x[d]) & _M32
        x[b] = _rotl(x[b] ^ x[c], 12)
        x[a] = (x[a] + x[b]) & _M32
        x[d] = _rotl(x[d] ^ x[a], 8)
        x[c] = (x[c] + x[d]) & _M32
        x[b] = _rotl(x[b] ^ x[c], 7)

    for _ in range(4):  # 8 rounds = 4 double rounds
        qr(0, 4, 8, 12)
        qr(1, 5, 9, 13)
        qr(2, 6, 10, 14)
        qr(3, 7, 11, 15)
        qr(0, 5, 10, 15)
        qr(1, 6, 11, 12)
        qr(2, 7, 8, 13)
        qr(3, 4, 9, 14)
    return [(a + b) & _M32 for a, b in zip(x, s)]


class ChaCha8:
    """Rust's ``rand_chacha::ChaCha8Rng::seed_from_u64(seed)`` and rand 0.9's ``random::<f64>()``,
    bit for bit (so Python gets the initial states the Rust code draws)."""

    def __init__(self, seed):
        state = int(seed) & 0xFFFFFFFFFFFFFFFF
        key = []
        for _ in range(8):  # rand_core's seed_from_u64: PCG32 fills the 32-byte seed
            state = (state * 6364136223846793005 + 11634580027462260723) & 0xFFFFFFFFFFFFFFFF
            xorshifted = (((state >> 18) ^ state) >> 27) & _M32
            rot = state >> 59
            key.append(((xorshifted >> rot) | (xorshifted << ((32 - rot) & 31))) & _M32)
        self._key = key
        self._counter = 0
        self._words = []

    def next_u32(self):
        """The next 32-bit output word."""
        if not self._words:
            self._words = _chacha8_block(self._key, self._counter)
            self._counter += 1
        return self._words.pop(0)

    def next_u64(self):
        """The next 64-bit output (two words, low first)."""
        lo = self.next_u32()
        return lo | (self.next_u32() << 32)

    def random(self):
        """A float in [0, 1): the top 53 bits of `next_u64`, times 2⁻⁵³."""
        return (self.next_u64() >> 11) * (1.0 / (1 << 53))


def random_initial_state(n_oscillators=16, seed=0, radius=INITIAL_RADIUS):
    """``InitialState::Random {seed, radius}.resolve(n)``: (x, y) per oscillator, area-uniform
    in the disc of `radius` (state units), from ChaCha8 seeded with `seed`; shape (n, 2)."""
    rng = ChaCha8(seed)
    out = np.zeros((n_oscillators, 2))
    for i in range(n_oscillators):
        u, v = rng.random(), rng.random()
        r = radius * np.sqrt(u)
        th = TAU * v
        out[i] = (r * np.cos(th), r * np.sin(th))
    return out


# ------------------------------------------------------------------ the network
def _drive_omega(d):
    return [TAU * nu_hz(float(d[0])) / OMEGA_SCALE]


def _drive_r(d):
    return [amplitude(float(d[0])) / AMPLITUDE_SCALE]


def _recurrent(v):
    """τ·f(v) + [x, y] with f = paper eqs. 5–6 (network.rs `paper_dynamics`)."""
    x, y = v[0], v[1]
    w = OMEGA_SCALE * v[2]
    r_t = AMPLITUDE_SCALE * v[3]
    g = CONVERGENCE * (r_t * r_t - (x * x + y * y))
    tau = RECURRENT_TAU_S
    return [tau * (g * x - w * y) + x, tau * (g * y + w * x) + y]


def _coupling_fn(phi, receiver_first):
    """The coupling term of one end of a pair (network.rs `coupling_term`), in units of s_ω."""
    c, s = np.cos(phi), np.sin(phi)
    w = COUPLING_WEIGHT / OMEGA_SCALE

    def term(v):
        if receiver_first:
            xr, yr, xs, ys = v[0], v[1], v[2], v[3]
        else:
            xr, yr, xs, ys = v[2], v[3], v[0], v[1]
        r = max(np.hypot(xr, yr), R_FLOOR)
        return [(w / r) * ((xr * ys - xs * yr) * c - (xr * xs + yr * ys) * s)]

    return term


@dataclass
class PaperCpg:
    """Handles into the network `paper_cpg` builds.

    Attributes
    ----------
    network : nengo.Network
    oscillators : list of nengo.Ensemble
        ``osc{i}``, by oscillator index (even = left).
    couplings : list of nengo.Ensemble
        ``coupling{lo}_{up}``, in `coupling_pairs` order.
    drive_populations : list of nengo.Ensemble
        The Direct ``drive_left``, ``drive_right``.
    drive_node, perturbation_node, init_node : nengo.Node
        ``drive_in``, ``perturbation_in``, ``init_in``.
    probes : list of nengo.Probe
        Decoded 4-D state of each oscillator, Lowpass(5 ms).
    recurrent_connections : list of nengo.Connection
        The recurrence of each oscillator.
    coupling_connections : list of nengo.Connection
        The two decoded coupling terms of each pair (lower end first).
    initial_state : ndarray
        (x0, y0) per oscillator (state units) that the start-up pulse sets; zeros for none.
    n_segments : int
    alpha : float
        Output gain of Ψ (rad per state unit).
    """

    network: nengo.Network
    oscillators: list
    couplings: list
    drive_populations: list
    drive_node: nengo.Node
    perturbation_node: nengo.Node
    init_node: nengo.Node
    probes: list
    recurrent_connections: list = field(default_factory=list)
    coupling_connections: list = field(default_factory=list)
    initial_state: np.ndarray = None
    n_segments: int = 8
    alpha: float = ALPHA


def paper_cpg(
    neurons_per_ensemble=2000,
    seed=0,
    drive=(3.0, 3.0),
    initial="random",
    initial_seed=None,
    initial_radius=INITIAL_RADIUS,
    perturbation=None,
    n_segments=8,
    neuron_type=None,
    dt=0.001,
):
    """The ``paper`` CPG network of `cpg::build_network` in Nengo (see the module docstring).

    Parameters
    ----------
    neurons_per_ensemble : int
        Neurons of each oscillator and coupling ensemble (38 ensembles for 8 segments).
    seed : int or None
        Seed of the `nengo.Network` (Nengo's per-object seeds derive from it).
    drive : (float, float) or callable
        Drives (d_left, d_right) (unitless), or a function ``t -> (d_left, d_right)`` of the
        time t (s). bench_paper: (3, 3).
    initial : {"random", "zero"} or array_like
        Initial (x, y) per oscillator: ``"random"`` is ``InitialState::Random`` with
        `initial_seed` and `initial_radius` (bench_paper's start), ``"zero"`` no start-up pulse
        (the paper ODE stays at the origin), or an (n_oscillators, 2) array (state units).
    initial_seed : int, optional
        Seed of the ChaCha8 draw of the random initial state; default `seed` (as bench_paper,
        which uses one seed for both), or 0 when `seed` is None.
    initial_radius : float
        Radius of the disc of random initial states (state units).
    perturbation : callable, optional
        ``t -> array of shape (n_oscillators, 4)``: perturbation [ẋ, ẏ (state units/s),
        ω̄ (rad/s), R (state units)] per oscillator at time t (s) (docs/cpg.md §5); None = 0.
    n_segments : int
        Segments (joints); 2·n_segments oscillators.
    neuron_type : nengo.neurons.NeuronType, optional
        Neuron type of the oscillator and coupling ensembles (default LIF();
        ``nengo.Direct()`` gives the Direct-mode model).
    dt : float
        Simulation step (s) the start-up pulse is laid out for: it lasts
        round(INIT_WINDOW_S / dt) steps at (x0, y0) / (steps·dt).

    Returns
    -------
    PaperCpg
        The network (``.network``) and handles to its objects and probes.
    """
    n = 2 * n_segments
    if neuron_type is None:
        neuron_type = nengo.LIF()
    if isinstance(initial, str):
        if initial == "random":
            if initial_seed is None:
                initial_seed = 0 if seed is None else seed
            x0 = random_initial_state(n, initial_seed, initial_radius)
        elif initial == "zero":
            x0 = None
        else:
            raise ValueError(f"initial = {initial!r}: expected 'random', 'zero' or an array")
    else:
        x0 = np.asarray(initial, dtype=float)
        if x0.shape != (n, 2):
            raise ValueError(f"initial has shape {x0.shape}, expected ({n}, 2)")
    syn = nengo.Lowpass(SYNAPSE_TAU_S)
    tau = RECURRENT_TAU_S

    # start-up pulse (spiking.rs): (x0, y0)/T for steps 0..init_steps-1, i.e. Nengo times
    # dt..init_steps·dt
    init_steps = max(int(round(INIT_WINDOW_S / dt)), 1)
    if x0 is None:
        pulse = np.zeros(2 * n)
    else:
        pulse = (x0 * (1.0 / (init_steps * dt))).ravel()
    t_end_pulse = (init_steps + 0.5) * dt
    zeros_init = np.zeros(2 * n)

    def init_fn(t):
        return pulse if t < t_end_pulse else zeros_init

    with nengo.Network(seed=seed, label="paper_cpg") as net:
        # inputs (network.rs `inputs`)
        if callable(drive):
            drive_node = nengo.Node(lambda t: np.asarray(drive(t), dtype=float), size_out=2,
                                    label="drive_in")
        else:
            drive_node = nengo.Node(np.asarray(drive, dtype=float), label="drive_in")
        if perturbation is None:
            pert_node = nengo.Node(np.zeros(4 * n), label="perturbation_in")
        else:
            pert_node = nengo.Node(
                lambda t: np.asarray(perturbation(t), dtype=float).ravel(),
                size_out=4 * n,
                label="perturbation_in",
            )
        init_node = nengo.Node(init_fn, size_out=2 * n, label="init_in")
        # drive populations (Direct, one per side)
        sides = []
        for s, label in enumerate(("drive_left", "drive_right")):
            e = nengo.Ensemble(1, 1, neuron_type=nengo.Direct(), label=label)
            nengo.Connection(drive_node[s], e, synapse=syn)
            sides.append(e)
        # oscillators
        oscs, recs = [], []
        pert_t = np.diag([tau, tau, 1.0 / OMEGA_SCALE, 1.0 / AMPLITUDE_SCALE])
        for i in range(n):
            e = nengo.Ensemble(
                neurons_per_ensemble,
                4,
                radius=OSCILLATOR_RADIUS,
                neuron_type=neuron_type,
                label=f"osc{i}",
            )
            side = sides[i % 2]
            nengo.Connection(side, e[2], function=_drive_omega, synapse=syn,
                             label=f"drive_omega{i}")
            nengo.Connection(side, e[3], function=_drive_r, synapse=syn, label=f"drive_r{i}")
            recs.append(
                nengo.Connection(e, e[:2], function=_recurrent, synapse=nengo.Lowpass(tau),
                                 label=f"recurrent{i}")
            )
            nengo.Connection(pert_node[4 * i:4 * i + 4], e, transform=pert_t, synapse=syn,
                             label=f"perturbation{i}")
            nengo.Connection(init_node[2 * i:2 * i + 2], e[:2], transform=tau,
                             synapse=nengo.Lowpass(tau), label=f"init{i}")
            oscs.append(e)
        # couplings
        coups, coup_conns = [], []
        for lo, up, phi_lo, phi_up in coupling_pairs(n_segments):
            c = nengo.Ensemble(
                neurons_per_ensemble,
                4,
                radius=COUPLING_RADIUS,
                neuron_type=neuron_type,
                label=f"coupling{lo}_{up}",
            )
            nengo.Connection(oscs[lo][:2], c[:2], synapse=syn)
            nengo.Connection(oscs[up][:2], c[2:], synapse=syn)
            coup_conns.append(
                nengo.Connection(c, oscs[lo][2], function=_coupling_fn(phi_lo, True),
                                 synapse=syn, label=f"coupling{lo}_{up}_to{lo}")
            )
            coup_conns.append(
                nengo.Connection(c, oscs[up][2], function=_coupling_fn(phi_up, False),
                                 synapse=syn, label=f"coupling{lo}_{up}_to{up}")
            )
            coups.append(c)
        probes = [nengo.Probe(e, synapse=nengo.Lowpass(SYNAPSE_TAU_S)) for e in oscs]
    return PaperCpg(
        network=net,
        oscillators=oscs,
        couplings=coups,
        drive_populations=sides,
        drive_node=drive_node,
        perturbation_node=pert_node,
        init_node=init_node,
        probes=probes,
        recurrent_connections=recs,
        coupling_connections=coup_conns,
        initial_state=np.zeros((n, 2)) if x0 is None else x0,
        n_segments=n_segments,
        alpha=ALPHA,
    )


# ------------------------------------------------------------------ gait metrics (metrics.rs)
class NoGaitError(ValueError):
    """No joint target Ψ oscillates (metrics.rs `MetricsError::NoGait`): none has a fitted
    amplitude ≥ `MIN_GAIT_AMPLITUDE_RAD` with a sinusoid explaining ≥ `MIN_GAIT_FIT_SHARE` of
    its variance, so the CPG has no gait frequency."""


def wrap_pi(a):
    """An angle wrapped to (−π, π] (rad)."""
    w = a - TAU * np.floor((a + np.pi) / TAU)
    if w <= -np.pi:
        return w + TAU
    if w > np.pi:
        return w - TAU
    return w


def _hann(n):
    if n < 2:
        return np.ones(n)
    return 0.5 - 0.5 * np.cos(TAU * np.arange(n) / (n - 1))


def _dtft_power(xw, dt, f):
    z = np.exp(-1j * TAU * f * dt * np.arange(len(xw)))
    return float(np.abs(np.dot(xw, z)) ** 2)


def _lsq_sine(signal, dt, t0, f):
    """[m, b, c] of m + b cos(ωt) + c sin(ωt) by the normal equations, and the energy it
    explains; None when singular (metrics.rs `lsq_sine`)."""
    om = TAU * f
    t = t0 + np.arange(len(signal)) * dt
    a = np.stack([np.ones_like(t), np.cos(om * t), np.sin(om * t)])
    ata = a @ a.T
    atb = a @ signal
    d = np.linalg.det(ata)
    if not np.isfinite(d) or abs(d) < 1e-12 * max(abs(ata[0, 0]), 1e-300) ** 3:
        return None
    sol = np.linalg.solve(ata, atb)
    return sol, float(sol @ atb)


def _golden_max(fn, a, b, tol, iters=60):
    g = (np.sqrt(5.0) - 1.0) / 2.0
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = fn(c), fn(d)
    for _ in range(iters):
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = fn(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = fn(d)
        if b - a < tol:
            break
    return 0.5 * (a + b)


def dominant_frequency_hz(signal, dt):
    """Dominant frequency (Hz) of a signal sampled every `dt` s (metrics.rs
    `dominant_frequency_hz`): Hann-windowed FFT zero-padded ×4 for the coarse peak (ignoring
    frequencies below 1.5 cycles per window), refined by golden-section search on the windowed
    DTFT power, then on the energy explained by a least-squares sinusoid fit."""
    s = np.asarray(signal, dtype=float)
    n = len(s)
    if n < 16 or not np.all(np.isfinite(s)):
        raise ValueError(f"signal of {n} samples (needs >= 16 finite ones)")
    xw = (s - s.mean()) * _hann(n)
    if np.all(np.abs(xw) < 1e-300):
        raise NoGaitError("signal does not oscillate")
    nfft = 1 << int(np.ceil(np.log2(4 * n)))
    spec = np.abs(np.fft.fft(xw, nfft)[: nfft // 2]) ** 2
    df = 1.0 / (nfft * dt)
    t_win = n * dt
    k_min = max(int(np.ceil((1.5 / t_win) / df)), 1)
    if k_min >= nfft // 2:
        raise NoGaitError("signal does not oscillate")
    k_best = k_min + int(np.argmax(spec[k_min:]))
    if spec[k_best] <= 0.0:
        raise NoGaitError("signal does not oscillate")
    f_dtft = _golden_max(
        lambda f: _dtft_power(xw, dt, f), (k_best - 1.0) * df, (k_best + 1.0) * df,
        1e-9 * max(df, 1e-12),
    )
    half = 0.25 / t_win

    def energy(f):
        r = _lsq_sine(s, dt, 0.0, f)
        return -np.inf if r is None else r[1]

    return _golden_max(energy, max(f_dtft - half, 0.5 * f_dtft), f_dtft + half, 1e-10 * f_dtft)


def fit_sine(signal, dt, t0, frequency_hz):
    """Least-squares m + A cos(2πf t + φ) at t = t0 + k·dt (metrics.rs `fit_sine`).

    Returns
    -------
    dict
        ``amplitude``, ``mean`` (signal units), ``phase_rad`` (at t = 0, in (−π, π]),
        ``residual_rms``, ``frequency_hz``.
    """
    s = np.asarray(signal, dtype=float)
    r = _lsq_sine(s, dt, t0, frequency_hz)
    if r is None:
        raise NoGaitError("signal does not oscillate")
    (m, b, c), _ = r
    om = TAU * frequency_hz
    t = t0 + np.arange(len(s)) * dt
    res = s - (m + b * np.cos(om * t) + c * np.sin(om * t))
    return {
        "frequency_hz": float(frequency_hz),
        "amplitude": float(np.hypot(b, c)),
        "mean": float(m),
        "phase_rad": wrap_pi(float(np.arctan2(-c, b))),
        "residual_rms": float(np.sqrt(np.mean(res**2))),
    }


def _fit_share(fit):
    sine = 0.5 * fit["amplitude"] ** 2
    total = sine + fit["residual_rms"] ** 2
    return sine / total if total > 0 else 0.0


def psi_from_states(states, alpha=ALPHA):
    """Joint targets Ψ_k = α(x̂_{2k+1} − x̂_{2k}) (rad), x̂_i = r_i + x_i, from the decoded
    states, an array (n_oscillators, n_samples, ≥ 2) or a list of (n_samples, 4) arrays."""
    xs = np.array([np.asarray(v)[:, 0] for v in states])
    ys = np.array([np.asarray(v)[:, 1] for v in states])
    x_hat = np.hypot(xs, ys) + xs
    return alpha * (x_hat[1::2] - x_hat[0::2]), x_hat


def gait_metrics(psi, dt, t, t_from, t_to=None):
    """Gait statistics of joint targets `psi` (n_joints, n_samples) (rad) sampled at times `t`
    (s) over [t_from, t_to) (metrics.rs `gait_report`).

    Returns
    -------
    dict
        ``frequency_hz`` (mean over joints of each Ψ_k's dominant frequency),
        ``frequency_hz_per_joint``, ``psi_amplitude_rad``, ``psi_mean_rad`` (fits at that
        frequency), ``neighbour_lag_rad`` (lag of joint k + 1 behind joint k, in (−π, π]),
        ``joint_lag_rad`` and ``joint_lag_s`` (behind joint 0, unwrapped along the chain),
        ``wave_number`` (mean neighbour lag × n_joints / 2π), ``t0_s``, ``t1_s``.

    Raises
    ------
    NoGaitError
        When no Ψ_k oscillates (amplitude < 0.02 rad or a sinusoid explaining < ½).
    """
    t = np.asarray(t, dtype=float)
    t_to = np.inf if t_to is None else t_to
    i0 = int(np.searchsorted(t, t_from - 1e-9 * dt, side="left"))
    i1 = int(np.searchsorted(t, t_to - 1e-9 * dt, side="left"))
    if i1 - i0 < 16:
        raise ValueError(f"window [{t_from}, {t_to}) s holds {i1 - i0} samples (needs >= 16)")
    psi = np.asarray(psi, dtype=float)[:, i0:i1]
    t_start = float(t[i0])
    freqs = [dominant_frequency_hz(p, dt) for p in psi]
    f = float(np.mean(freqs))
    fits = [fit_sine(p, dt, t_start, f) for p in psi]
    if not any(
        s["amplitude"] >= MIN_GAIT_AMPLITUDE_RAD and _fit_share(s) >= MIN_GAIT_FIT_SHARE
        for s in fits
    ):
        big = max(fits, key=lambda s: s["amplitude"])
        raise NoGaitError(
            f"the CPG does not oscillate: largest Ψ amplitude {big['amplitude']:.3e} rad, its "
            f"sinusoid explains {100 * _fit_share(big):.0f} % of its variance: no gait"
        )
    neighbour = [wrap_pi(fits[k - 1]["phase_rad"] - fits[k]["phase_rad"])
                 for k in range(1, len(fits))]
    joint_lag = np.concatenate([[0.0], np.cumsum(neighbour)])
    return {
        "t0_s": float(t_from),
        "t1_s": float(t_to),
        "frequency_hz": f,
        "frequency_hz_per_joint": [float(v) for v in freqs],
        "psi_amplitude_rad": [s["amplitude"] for s in fits],
        "psi_mean_rad": [s["mean"] for s in fits],
        "neighbour_lag_rad": [float(v) for v in neighbour],
        "joint_lag_rad": [float(v) for v in joint_lag],
        "joint_lag_s": [float(v / (TAU * f)) for v in joint_lag],
        "wave_number": float(np.mean(neighbour) * len(fits) / TAU) if neighbour else 0.0,
    }


def frequency_and_phase(sim, handles, t_from=None, t_to=None):
    """The CPG's gait frequency (Hz) and phase lags from a run of `paper_cpg`'s network.

    Ψ is formed from the probed states like spiking.rs does (x̂ = r + x,
    Ψ_k = α(x̂_{2k+1} − x̂_{2k})) and analysed like bench_paper analyses its trace
    (`gait_report`: per-joint dominant frequency, mean over joints, sinusoid fits, lags).

    Parameters
    ----------
    sim : nengo.Simulator or scpg.Simulator
        A simulator that has run the network of `handles`.
    handles : PaperCpg
        What `paper_cpg` returned.
    t_from : float, optional
        Start of the analysis window (s); default half the run (bench_paper's window).
    t_to : float, optional
        End of the window (s); default the end of the run.

    Returns
    -------
    dict
        `gait_metrics`' result (``frequency_hz``, ``neighbour_lag_rad``, ``wave_number``, ...).
    """
    t = sim.trange()
    if t_from is None:
        t_from = 0.5 * sim.n_steps * sim.dt
    psi, _ = psi_from_states([sim.data[p] for p in handles.probes], handles.alpha)
    return gait_metrics(psi, sim.dt, t, t_from, t_to)
