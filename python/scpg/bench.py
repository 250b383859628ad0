"""Benchmark: the paper CPG on `nengo.Simulator`, on `scpg.Simulator`, and in Rust.

Run as ``python -m scpg.bench [--neurons 2000] [--seconds 10] [--threads N] [--skip-nengo]
[--skip-rust] [--json OUT]``.

Builds the network of `scpg.networks.paper_cpg` (38 ensembles of `--neurons` LIF neurons,
drives (3, 3), bench_paper's random start) once, then, in this one process, builds and runs it
with `nengo.Simulator` and with `scpg.Simulator` (dt = 1 ms, ``progress_bar=False``), timing the
build (the Simulator's constructor: for Nengo the whole builder, for scpg the translation plus
the Rust build) and the run (``sim.run(seconds)``) in wall-clock seconds, and measuring the gait
frequency (Hz) of each over the last half of the run (`scpg.networks.frequency_and_phase`, the
method of the Rust ``gait_report``). Then, when the Rust example binary is there
(``target/release/examples/bench_paper``, built by ``cargo build --release -p cpg --example
bench_paper``), it runs it in a subprocess with the same size, duration and threads and
``--no-cache``, and parses the JSON of its last line, so that the cost of the Python frontend
shows as the ratio scpg.Simulator run / bench_paper run. (bench_paper's network is the same
description, but its neurons are nef's own draws, not Nengo's: see `scpg.networks`.)

Cold builds for everyone: Nengo's decoder cache is disabled (``nengo.rc``), scpg's with
``SCPG_NO_DECODER_CACHE=1`` (set in this process's environment before the build),
bench_paper's with ``--no-cache``.

Threads: `--threads N` (default: all cores) is given to `scpg.Simulator` and bench_paper and
is also the thread count of the OpenBLAS libraries NumPy and SciPy bring (Nengo's solves and
dot products), set at run time through their ``*_set_num_threads`` entry points
(`limit_blas_threads`), so every contender gets the same cores. On a machine shared with other
work, multi-threaded OpenBLAS can be several times slower than one thread (its threads spin
waiting for each other), so the numbers of a loaded machine are indicative only.

Progress lines go to stderr, the result table to stdout.
"""

import argparse
import ctypes
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

_BLAS_SETTERS = (
    "openblas_set_num_threads",
    "scipy_openblas_set_num_threads",
    "scipy_openblas_set_num_threads64_",
    "openblas_set_num_threads64_",
    "MKL_Set_Num_Threads",
)


def limit_blas_threads(n):
    """Sets the thread count of every OpenBLAS (or MKL) library loaded in this process.

    Parameters
    ----------
    n : int
        Threads per BLAS call.

    Returns
    -------
    list of str
        The file names of the libraries that took the setting (empty where none is found,
        e.g. off Linux: then only ``OPENBLAS_NUM_THREADS`` for libraries loaded later).
    """
    os.environ["OPENBLAS_NUM_THREADS"] = str(n)
    os.environ["OMP_NUM_THREADS"] = str(n)
    try:  # load SciPy's own BLAS now, so that it takes the setting too
        import scipy.linalg  # noqa: F401
    except ImportError:
        pass
    done = []
    paths = set()
    try:
        with open("/proc/self/maps") as fh:
            for ln in fh:
                parts = ln.split()
                name = os.path.basename(parts[-1]) if len(parts) >= 6 else ""
                if ".so" in name and ("openblas" in name or "mkl" in name):
                    paths.add(parts[-1])
    except OSError:
        return done
    for path in sorted(paths):
        name = os.path.basename(path)
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for sym in _BLAS_SETTERS:
            fn = getattr(lib, sym, None)
            if fn is not None:
                fn(ctypes.c_int(n))
                done.append(name)
                break
    return done


def _log(msg):
    print(msg, file=sys.stderr, flush=True)


def _run_simulator(make_sim, handles, seconds, label):
    """Builds (timed), runs (timed) and measures one simulator; returns a result dict."""
    from .networks import NoGaitError, frequency_and_phase

    _log(f"[{label}] building ...")
    t0 = time.perf_counter()
    sim = make_sim()
    build_s = time.perf_counter() - t0
    _log(f"[{label}] built in {build_s:.2f} s; running {seconds:g} s ...")
    try:
        t0 = time.perf_counter()
        sim.run(seconds)
        run_s = time.perf_counter() - t0
        _log(f"[{label}] ran in {run_s:.2f} s")
        out = {"build_s": build_s, "run_s": run_s, "realtime_factor": seconds / run_s}
        try:
            m = frequency_and_phase(sim, handles)
            out.update(
                frequency_hz=m["frequency_hz"],
                psi_amplitude_rad=m["psi_amplitude_rad"][0],
                wave_number=m["wave_number"],
            )
        except NoGaitError as e:
            out.update(frequency_hz=None, psi_amplitude_rad=None, wave_number=None,
                       note=str(e))
        stats = getattr(sim, "build_stats", None)
        if stats is not None:
            out["rust_build"] = dict(stats)
    finally:
        sim.close()
    return out


def default_rust_binary():
    """Where ``cargo build --release -p cpg --example bench_paper`` puts the binary."""
    return Path(__file__).resolve().parents[2] / "target" / "release" / "examples" / "bench_paper"


def run_bench_paper(binary, neurons, seconds, threads, seed=0):
    """Runs the Rust benchmark (cold decoder cache) and returns the JSON of its last line."""
    cmd = [str(binary), "--neurons", str(neurons), "--seconds", str(seconds),
           "--threads", str(threads), "--seed", str(seed), "--no-cache"]
    _log(f"[bench_paper] {' '.join(cmd[1:])} ...")
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"bench_paper exited {proc.returncode}: {proc.stderr.strip()}")
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    res = json.loads(lines[-1])
    _log(f"[bench_paper] built in {res['build_s']:.2f} s, ran in {res['run_s']:.2f} s")
    return res


def _fmt(v, spec):
    return "-" if v is None else format(v, spec)


def main(argv=None):
    """Command-line entry point (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m scpg.bench", description=__doc__.split("\n")[0])
    ap.add_argument("--neurons", type=int, default=2000,
                    help="neurons per oscillator and coupling ensemble (default 2000)")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated time in s (default 10)")
    ap.add_argument("--threads", type=int, default=None,
                    help="threads for scpg, bench_paper and BLAS (default: all cores)")
    ap.add_argument("--seed", type=int, default=0, help="network seed (default 0)")
    ap.add_argument("--skip-nengo", action="store_true", help="do not run nengo.Simulator")
    ap.add_argument("--skip-rust", action="store_true", help="do not run bench_paper")
    ap.add_argument("--rust-binary", type=Path, default=None,
                    help="the bench_paper binary (default: target/release/examples/bench_paper)")
    ap.add_argument("--json", metavar="OUT", type=Path, default=None,
                    help="also write the results as JSON to OUT")
    args = ap.parse_args(argv)
    if args.neurons < 1:
        ap.error(f"--neurons {args.neurons}: expected an integer >= 1")
    if not (np.isfinite(args.seconds) and args.seconds >= 0.1):
        ap.error(f"--seconds {args.seconds}: expected a number >= 0.1")
    threads = args.threads if args.threads is not None else (os.cpu_count() or 1)
    if threads < 1:
        ap.error(f"--threads {threads}: expected an integer >= 1")

    blas = limit_blas_threads(threads)
    os.environ["SCPG_NO_DECODER_CACHE"] = "1"
    import nengo

    import scpg

    from .networks import paper_cpg

    nengo.rc.set("decoder_cache", "enabled", "False")
    dt = 0.001
    handles = paper_cpg(args.neurons, seed=args.seed, dt=dt)
    n_ens = len(handles.oscillators) + len(handles.couplings)
    results = {
        "neurons_per_ensemble": args.neurons,
        "ensembles": n_ens,
        "neurons_total": n_ens * args.neurons,
        "seconds": args.seconds,
        "dt_s": dt,
        "seed": args.seed,
        "threads": threads,
        "blas_libraries_limited": blas,
        "versions": {"nengo": nengo.__version__, "scpg": scpg.__version__,
                     "numpy": np.__version__},
    }
    _log(f"paper CPG: {n_ens} ensembles x {args.neurons} LIF neurons, {args.seconds:g} s, "
         f"{threads} thread(s), BLAS limited in {blas or 'no library'}")
    if not args.skip_nengo:
        results["nengo"] = _run_simulator(
            lambda: nengo.Simulator(handles.network, dt=dt, progress_bar=False),
            handles, args.seconds, "nengo.Simulator",
        )
    results["scpg"] = _run_simulator(
        lambda: scpg.Simulator(handles.network, dt=dt, progress_bar=False, threads=threads),
        handles, args.seconds, "scpg.Simulator",
    )
    if not args.skip_rust:
        binary = args.rust_binary or default_rust_binary()
        if binary.exists():
            try:
                results["bench_paper"] = run_bench_paper(
                    binary, args.neurons, args.seconds, threads, args.seed
                )
            except (RuntimeError, ValueError, OSError) as e:
                _log(f"[bench_paper] failed: {e}")
                results["bench_paper_error"] = str(e)
        else:
            _log(f"[bench_paper] no binary at {binary}: build it with `cargo build --release "
                 "-p cpg --example bench_paper`, or pass --skip-rust")
            results["bench_paper_error"] = f"no binary at {binary.name}"

    # ---- the table
    print(f"paper CPG: {n_ens} ensembles x {args.neurons} LIF neurons "
          f"({n_ens * args.neurons} total), {args.seconds:g} s at dt = 1 ms, drives (3, 3), "
          f"seed {args.seed}, {threads} thread(s), decoder caches off")
    print(f"{'':22s}{'build (s)':>11s}{'run (s)':>11s}{'x real time':>13s}{'freq (Hz)':>11s}"
          f"{'Ψ0 amp (rad)':>14s}")
    rows = [("nengo.Simulator", "nengo"), ("scpg.Simulator", "scpg"),
            ("bench_paper (Rust)", "bench_paper")]
    for name, key in rows:
        r = results.get(key)
        if r is None:
            continue
        print(f"{name:22s}{r['build_s']:11.2f}{r['run_s']:11.2f}{r['realtime_factor']:13.3f}"
              f"{_fmt(r.get('frequency_hz'), '11.4f'):>11s}"
              f"{_fmt(r.get('psi_amplitude_rad'), '14.4f'):>14s}")
    ratios = {}
    n, s, rb = results.get("nengo"), results["scpg"], results.get("bench_paper")
    if n is not None:
        ratios["nengo_over_scpg_build"] = n["build_s"] / s["build_s"]
        ratios["nengo_over_scpg_run"] = n["run_s"] / s["run_s"]
        if n.get("frequency_hz") and s.get("frequency_hz"):
            ratios["scpg_over_nengo_frequency"] = s["frequency_hz"] / n["frequency_hz"]
    if rb is not None:
        ratios["scpg_over_bench_paper_build"] = s["build_s"] / rb["build_s"]
        ratios["scpg_over_bench_paper_run"] = s["run_s"] / rb["run_s"]
    results["ratios"] = ratios
    if n is not None:
        print(f"nengo.Simulator / scpg.Simulator: build {ratios['nengo_over_scpg_build']:.1f}x, "
              f"run {ratios['nengo_over_scpg_run']:.1f}x"
              + (f"; frequency scpg/nengo {ratios['scpg_over_nengo_frequency']:.4f}"
                 if "scpg_over_nengo_frequency" in ratios else ""))
    if rb is not None:
        print(f"scpg.Simulator / bench_paper: build {ratios['scpg_over_bench_paper_build']:.2f}x,"
              f" run {ratios['scpg_over_bench_paper_run']:.2f}x")
    rbs = s.get("rust_build") or {}
    if "total_s" in rbs:
        print(f"scpg.Simulator build: {rbs['total_s']:.2f} s in Rust (decoder solves "
              f"{rbs.get('solve_s', float('nan')):.2f} s summed over threads), "
              f"{s['build_s'] - rbs['total_s']:.2f} s in Python (translation: Nengo's draws, "
              "functions at the eval points)")
    for name, key in rows:
        note = (results.get(key) or {}).get("note")
        if note:
            print(f"{name}: {note}")
    if args.json is not None:
        tmp = tempfile.NamedTemporaryFile("w", delete=False, dir=args.json.parent or ".",
                                          suffix=".tmp")
        with tmp:
            json.dump(results, tmp, indent=2)
        os.replace(tmp.name, args.json)
        _log(f"results written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
