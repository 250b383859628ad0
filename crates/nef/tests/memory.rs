//! A build too large for the machine's memory is refused up front with a typed error naming the
//! ensemble and the sizes, never an allocation failure (an abort) in a decoder solve.

mod common;
use common::opts;
use nef::builder::{check_build_memory, default_n_eval_points, estimate_build_bytes};
use nef::*;
use std::time::Instant;

/// One ensemble of `n` neurons in `d` dimensions with a decoded probe (so it has a solve).
fn probed(n: usize, d: usize) -> Network {
    let mut net = Network::new();
    let a = net.add_ensemble(Ensemble::new(n, d).label("big"));
    net.probe(Probe::decoded(a));
    net
}

#[test]
fn too_large_a_build_is_refused_before_any_allocation() {
    // 100 000 neurons: activities 200 000 × 100 000 and a 100 000² Gram matrix, 240 GB.
    let net = probed(100_000, 1);
    let need = estimate_build_bytes(&net, 1);
    assert!(need > 240_000_000_000 && need < 241_000_000_000, "{need}");
    let t = Instant::now();
    let err = match Simulator::with_options(&net, 0.001, 0, opts(1)) {
        Ok(_) => panic!("a 240 GB build must be refused on this machine"),
        Err(e) => e,
    };
    assert!(
        t.elapsed().as_secs_f64() < 5.0,
        "refused late: {:?}",
        t.elapsed()
    );
    let BuildError::TooLarge {
        object,
        bytes_needed,
        bytes_available,
    } = &err
    else {
        panic!("expected TooLarge, got {err}");
    };
    assert_eq!(*bytes_needed, need);
    assert!(bytes_available < bytes_needed);
    assert!(
        object.contains("\"big\"") && object.contains("100000 neurons"),
        "{object}"
    );
    let msg = err.to_string();
    assert!(msg.contains("GiB") && msg.contains("available"), "{msg}");
}

#[test]
fn the_estimate_counts_the_solves_that_run_at_once() {
    let n = 2_000;
    let m = default_n_eval_points(n, 2);
    let one = estimate_build_bytes(&probed(n, 2), 1);
    // activities and Gram matrix dominate: 8·(m·n + n²)
    let core = 8 * (m * n + n * n) as u64;
    assert!(one >= core && one < core + core / 10, "{one} vs {core}");
    // two ensembles, two threads: both solves at once; one thread: one at a time
    let mut net = probed(n, 2);
    let b = net.add_ensemble(Ensemble::new(n, 2).label("b"));
    net.probe(Probe::decoded(b));
    let two_par = estimate_build_bytes(&net, 2);
    let two_seq = estimate_build_bytes(&net, 1);
    assert!(two_par > two_seq + core - core / 10, "{two_par} {two_seq}");
    // an ensemble without decoded outputs has no solve
    let mut quiet = Network::new();
    quiet.add_ensemble(Ensemble::new(n, 2));
    assert!(estimate_build_bytes(&quiet, 1) < 1_000_000);
    // the check compares with what is available
    assert!(check_build_memory(&net, 2, u64::MAX).is_ok());
    let e = check_build_memory(&net, 2, 1 << 20).unwrap_err();
    assert!(
        matches!(e, BuildError::TooLarge { bytes_available, .. } if bytes_available == 1 << 20),
        "{e}"
    );
    assert!(e.to_string().contains("2 solved at a time"), "{e}");
}
