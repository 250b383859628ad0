"""Nengo 4.1 Direct-mode replica of the authors' NRP brain (ijspeert_CPG.py + linear_gain.py),
written from docs/cpg.md §3, to give the `published`
preset an independent reference trace.

Usage: .venv-nengo/bin/python crates/cpg/scripts/nengo_direct_published.py DL DR SECONDS OUT.json
       (OUT.json = "-" writes the JSON to standard output)

Network (all Direct mode, dt = 1 ms, default 5 ms synapses unless stated):
  drive Node [DL, DR] -> drive ensemble (2-D) -> theta_i[2] (nu(d)/3) and theta_i[3] (R(d));
  theta_i recurrent -> theta_i[:2], f = [g(mu-r^2)x - w y, g(mu-r^2)y + w x], synapse 0.3 s;
  kick Node (0.1 for t < 0.1 s) -> theta_i[0] for every oscillator;
  per neighbouring pair (i < j) a 4-D coupling ensemble [x_i, y_i, x_j, y_j] decoding
  0.33 (10 / r_recv) [(x_r y_s - x_s y_r) cos phi - (x_r x_s + y_r y_s) sin phi] into dim 2 of
  each end; sink: theta -> Node with 20 ms, Psi_k = 0.15 (x_2k - x_2k+1).
Writes Psi per joint sampled every 10 ms, and the fitted statistics over t > 6 s.
"""
import json
import sys

import nengo
import numpy as np

dl, dr, T, out = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
tau, gamma = 0.3, 5.0


def nu(d):
    return (0.2 * d + 0.8) if 1 <= d <= 5 else 0.0


def big_r(d):
    return (0.065 * d + 0.196) if 1 <= d <= 5 else 0.0


def rec(s):
    x, y, w2, r = s
    if x == 0:
        x = 0.01
    mu, w, r2 = 2 * r, 3 * w2, x * x + y * y
    return [gamma * (mu - r2) * x - w * y, gamma * (mu - r2) * y + w * x]


def coup(phi):
    def f(s):
        xr, yr, xs, ys = s
        r = max(np.sqrt(xr * xr + yr * yr), 1e-5)
        return 0.33 * (10.0 / r) * ((xr * ys - xs * yr) * np.cos(phi) - (xr * xs + yr * ys) * np.sin(phi))

    return f


with nengo.Network() as net:
    inp = nengo.Node([dl, dr])
    drive = nengo.Ensemble(2, 2, neuron_type=nengo.Direct())
    nengo.Connection(inp, drive)
    kick = nengo.Node(lambda t: 0.1 if t < 0.1 else 0.0)
    th = []
    for i in range(16):
        e = nengo.Ensemble(2, 4, neuron_type=nengo.Direct(), radius=1.5)
        side = i % 2
        nengo.Connection(drive[side], e[2], function=lambda d: nu(d) / 3)
        nengo.Connection(drive[side], e[3], function=lambda d: big_r(d))
        nengo.Connection(e, e[:2], function=rec, synapse=tau)
        nengo.Connection(kick, e[0])
        th.append(e)
    pairs = []
    for i in range(16):
        if i + 2 < 16:
            pairs.append((i, i + 2, -np.pi / 4, np.pi / 4))
        if i % 2 == 0:
            pairs.append((i, i + 1, -np.pi, np.pi + 0.01))
    for i, j, phi_ij, phi_ji in pairs:
        c = nengo.Ensemble(2, 4, neuron_type=nengo.Direct(), radius=2)
        nengo.Connection(th[i][:2], c[:2])
        nengo.Connection(th[j][:2], c[2:])
        nengo.Connection(c, th[i][2], function=coup(phi_ij))
        fj = coup(phi_ji)
        nengo.Connection(c, th[j][2], function=lambda s, fj=fj: fj([s[2], s[3], s[0], s[1]]))
    probes = [nengo.Probe(e, synapse=0.02) for e in th]

with nengo.Simulator(net, dt=0.001, progress_bar=False) as sim:
    sim.run(T)
t = sim.trange()
X = np.array([sim.data[p][:, 0] for p in probes])
psi = 0.15 * (X[0::2] - X[1::2])
m = t > 6.0
tt = t[m]
stats = []
for k in range(8):
    s = psi[k][m]
    i = np.where((s[:-1] < 0) & (s[1:] >= 0))[0]
    tc = tt[i] - s[i] * (tt[i + 1] - tt[i]) / (s[i + 1] - s[i])
    f = (len(tc) - 1) / (tc[-1] - tc[0])
    a = np.vstack([np.ones_like(tt), np.cos(2 * np.pi * f * tt), np.sin(2 * np.pi * f * tt)]).T
    c, *_ = np.linalg.lstsq(a, s, rcond=None)
    stats.append(
        {"frequency_hz": f, "amplitude_rad": float(np.hypot(c[1], c[2])), "mean_rad": float(c[0]),
         "phase_rad": float(np.arctan2(-c[2], c[1])), "first_upcrossing_s": float(tc[0])}
    )
step = 10
doc = (
    {"nengo": nengo.__version__, "drives": [dl, dr], "dt_s": 0.001, "sample_every_s": 0.01,
     "t_s": [round(float(v), 6) for v in t[step - 1::step]],
     "psi_rad": [[round(float(v), 7) for v in row[step - 1::step]] for row in psi],
     "stats_after_6s": stats}
)
if out == "-":
    json.dump(doc, sys.stdout)
else:
    with open(out, "w") as fh:
        json.dump(doc, fh)
    print(json.dumps(stats[:2]))
