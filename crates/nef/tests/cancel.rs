//! `BuildOptions::cancel`: a set flag ends the build with `BuildError::Cancelled` before the
//! remaining decoder solves; an unset flag changes nothing (same solves as without one).

use nef::*;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

/// A chain of `k` ensembles of `n` neurons, each decoding into the next (one solve each).
fn chain(k: usize, n: usize) -> Network {
    let mut net = Network::new();
    let u = net.add_node(Node::constant(vec![0.5]));
    let mut prev = net.add_ensemble(Ensemble::new(n, 1).label("e0"));
    net.connect(u, prev, Connection::new());
    for i in 1..k {
        let e = net.add_ensemble(Ensemble::new(n, 1).label(format!("e{i}")));
        net.connect(prev, e, Connection::new());
        prev = e;
    }
    net
}

fn opts(cancel: Option<Arc<AtomicBool>>, progress: Option<builder::ProgressFn>) -> BuildOptions {
    BuildOptions {
        cache: CachePolicy::Disabled,
        progress,
        cancel,
        ..Default::default()
    }
}

#[test]
fn a_set_flag_cancels_before_any_solve() {
    let flag = Arc::new(AtomicBool::new(true));
    let solved = Arc::new(AtomicUsize::new(0));
    let s = solved.clone();
    let progress: builder::ProgressFn = Arc::new(move |_, _| {
        s.fetch_add(1, Ordering::Relaxed);
    });
    let r = build(&chain(6, 50), 0.001, 1, &opts(Some(flag), Some(progress)));
    assert!(matches!(r, Err(BuildError::Cancelled)), "{:?}", r.err());
    assert_eq!(solved.load(Ordering::Relaxed), 0);
}

#[test]
fn a_flag_set_during_the_build_stops_the_remaining_solves() {
    let flag = Arc::new(AtomicBool::new(false));
    let solved = Arc::new(AtomicUsize::new(0));
    let (f, s) = (flag.clone(), solved.clone());
    // Cancel from the progress callback once the first ensemble is solved.
    let progress: builder::ProgressFn = Arc::new(move |_, _| {
        s.fetch_add(1, Ordering::Relaxed);
        f.store(true, Ordering::Relaxed);
    });
    let k = 40;
    let r = build(&chain(k, 50), 0.001, 1, &opts(Some(flag), Some(progress)));
    assert!(matches!(r, Err(BuildError::Cancelled)), "{:?}", r.err());
    let n = solved.load(Ordering::Relaxed);
    // At most one solve in flight per thread when the flag was set.
    let threads = rayon::current_num_threads().max(1);
    assert!(
        n >= 1 && n <= threads,
        "{n} solves of {k} with {threads} threads"
    );
    assert_eq!(BuildError::Cancelled.to_string(), "build cancelled");
}

#[test]
fn an_unset_flag_gives_the_same_model() {
    let net = chain(3, 80);
    let with = build(
        &net,
        0.001,
        7,
        &opts(Some(Arc::new(AtomicBool::new(false))), None),
    )
    .unwrap();
    let without = build(&net, 0.001, 7, &opts(None, None)).unwrap();
    assert_eq!(with.connections.len(), without.connections.len());
    for (a, b) in with.connections.iter().zip(&without.connections) {
        assert_eq!(a.solver_rmses, b.solver_rmses);
    }
}
