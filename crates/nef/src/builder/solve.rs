//! Decoder solves (docs/semantics.md §3): activities at the eval points, LstsqL2 by a
//! Cholesky factorisation in faer shared by an ensemble's outputs, the decoder cache.

use super::model::*;
use super::validate::*;
use crate::cache::{DecoderCache, KeyHasher};
use crate::error::BuildError;
use crate::network::*;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::matmul::triangular::BlockStructure;
use faer::{Accum, Mat, Par};
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// One decoder solve asked of an ensemble: targets over its eval points.
pub(crate) struct DecodeJob {
    pub(crate) owner: String,
    pub(crate) slice: Range<usize>,
    pub(crate) function: Option<(usize, VectorFn)>,
    pub(crate) solver: Solver,
    /// The connection's own eval points (represented units, m × d), or `None` for the
    /// ensemble's.
    pub(crate) eval_points: Option<Vec<f64>>,
    /// m × fsize targets: given (`given_targets`) or filled in by [`compute_targets`].
    pub(crate) targets: Vec<f64>,
    pub(crate) given_targets: bool,
    pub(crate) fsize: usize,
    /// Filled in: decoders n × fsize, and rmses.
    pub(crate) decoders: Vec<f64>,
    pub(crate) rmses: Vec<f64>,
}

pub(crate) fn compute_targets(ens: &BuiltEnsemble, job: &mut DecodeJob) -> Result<(), BuildError> {
    if job.given_targets {
        return Ok(());
    }
    let d = ens.dimensions;
    let points = job.eval_points.as_deref().unwrap_or(&ens.eval_points);
    let m = points.len() / d;
    let w = job.slice.len();
    job.targets.clear();
    job.targets.reserve(m * job.fsize);
    for i in 0..m {
        let x = &points[i * d + job.slice.start..i * d + job.slice.start + w];
        match &job.function {
            None => job.targets.extend_from_slice(x),
            Some((fsize, f)) => {
                let y = f(x);
                check_output(&y, *fsize).map_err(|problem| BuildError::BadFunction {
                    object: job.owner.clone(),
                    problem: format!("{problem} at eval point {x:?}"),
                })?;
                job.targets.extend_from_slice(&y);
            }
        }
    }
    Ok(())
}

pub(crate) fn ensemble_key(ens: &BuiltEnsemble) -> KeyHasher {
    let mut h = KeyHasher::new();
    h.str(
        &ens.neuron
            .as_ref()
            .map(|t| t.cache_key())
            .unwrap_or_default(),
    )
    .u64(ens.n_neurons as u64)
    .u64(ens.dimensions as u64)
    .f64s(&[ens.radius])
    .f64s(&ens.gain)
    .f64s(&ens.bias)
    .f64s(&ens.encoders)
    .f64s(&ens.eval_points);
    h
}

/// Activity matrix `A (m × n)` in Hz of an ensemble over its eval points.
pub fn activities(ens: &BuiltEnsemble) -> Mat<f64> {
    activities_at(ens, &ens.eval_points)
}

/// Activity matrix `A (m × n)` in Hz of an ensemble at the given points (represented units,
/// `m × d` row-major).
pub fn activities_at(ens: &BuiltEnsemble, points: &[f64]) -> Mat<f64> {
    let d = ens.dimensions;
    let m = points.len() / d;
    let n = ens.n_neurons;
    let t = ens.neuron.as_ref().expect("neural ensemble");
    // eval points column by column, so the inner loop over eval points is contiguous
    let ep_cols: Vec<Vec<f64>> = (0..d)
        .map(|k| (0..m).map(|i| points[i * d + k]).collect())
        .collect();
    let mut a = Mat::<f64>::zeros(m, n);
    for j in 0..n {
        let col = a
            .col_mut(j)
            .try_as_col_major_mut()
            .expect("contiguous column")
            .as_slice_mut();
        col.fill(ens.bias[j]);
        for (k, epk) in ep_cols.iter().enumerate() {
            let e = ens.scaled_encoders[j * d + k];
            for (x, p) in col.iter_mut().zip(epk) {
                *x += p * e;
            }
        }
        t.rates_in_place(col);
    }
    a
}

/// Clears the upper halves of the AVX registers (`vzeroupper`). faer's AVX-512/AVX2 kernels can
/// return with them dirty; on recent Intel cores every later SSE instruction then pays a false
/// dependency (measured here: `log1p` in a loop 25× slower after one faer matmul). Called after
/// every faer call chain.
#[inline]
pub fn clear_upper_simd_state() {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx")]
        unsafe fn zeroupper() {
            std::arch::x86_64::_mm256_zeroupper();
        }
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: AVX is available (checked just above).
            unsafe { zeroupper() }
        }
    }
}

/// One solved decoder set: decoders (n × d, row-major) and RMS error per column.
pub type Solved = (Vec<f64>, Vec<f64>);

/// Nengo's `LstsqL2` with a Cholesky solve (docs/semantics.md §3): `σ = reg·max(A)`,
/// `(AᵀA + m σ² I) X = AᵀY`. Returns X (n × d, row-major) and the RMS error per target column.
/// Sequential (deterministic); the Gram matrix is factored once for all right-hand sides.
pub fn lstsq_l2(
    a: faer::MatRef<'_, f64>,
    targets: &[&[f64]],
    widths: &[usize],
    reg: f64,
) -> Result<Vec<Solved>, String> {
    lstsq_l2_cancellable(a, targets, widths, reg, false, &|| false).map_err(|e| match e {
        SolveStop::Failed(reason) => reason,
        SolveStop::Cancelled => "cancelled".to_string(),
    })
}

/// Nengo's `LstsqL2nz` with a Cholesky solve: as [`lstsq_l2`], but with one noise level per
/// neuron, `σ_j = reg·max|A|·√(fraction of rows where A_ij ≠ 0)` (a never-active neuron gets the
/// largest σ_j), added as `m σ_j²` to the Gram matrix's diagonal.
pub fn lstsq_l2nz(
    a: faer::MatRef<'_, f64>,
    targets: &[&[f64]],
    widths: &[usize],
    reg: f64,
) -> Result<Vec<Solved>, String> {
    lstsq_l2_cancellable(a, targets, widths, reg, true, &|| false).map_err(|e| match e {
        SolveStop::Failed(reason) => reason,
        SolveStop::Cancelled => "cancelled".to_string(),
    })
}

/// Why [`lstsq_l2_cancellable`] returned without decoders.
enum SolveStop {
    /// The factorisation failed (the reason, with σ and the largest activity).
    Failed(String),
    /// `cancelled()` returned true between two phases.
    Cancelled,
}

/// [`lstsq_l2`] (or [`lstsq_l2nz`] when `nonzero`), asking `cancelled()` before the Gram
/// matrix, before its factorisation and before the solve (the same arithmetic, so the same
/// bits).
fn lstsq_l2_cancellable(
    a: faer::MatRef<'_, f64>,
    targets: &[&[f64]],
    widths: &[usize],
    reg: f64,
    nonzero: bool,
    cancelled: &dyn Fn() -> bool,
) -> Result<Vec<Solved>, SolveStop> {
    if cancelled() {
        return Err(SolveStop::Cancelled);
    }
    let (m, n) = (a.nrows(), a.ncols());
    let max_a = (0..n)
        .flat_map(|j| (0..m).map(move |i| (i, j)))
        .map(|(i, j)| if nonzero { a[(i, j)].abs() } else { a[(i, j)] })
        .fold(0.0_f64, f64::max);
    let sigma = reg * max_a;
    // LstsqL2nz: σ_j = σ·√(fraction of nonzero activities of neuron j); zeros take the maximum
    let sigma_nz: Vec<f64> = if nonzero {
        let mut s: Vec<f64> = (0..n)
            .map(|j| {
                let nz = (0..m).filter(|&i| a[(i, j)] != 0.0).count();
                sigma * (nz as f64 / m as f64).sqrt()
            })
            .collect();
        let top = s.iter().copied().fold(0.0_f64, f64::max);
        s.iter_mut().filter(|x| **x == 0.0).for_each(|x| *x = top);
        s
    } else {
        Vec::new()
    };
    let mut g = Mat::<f64>::zeros(n, n);
    faer::linalg::matmul::triangular::matmul(
        g.as_mut(),
        BlockStructure::TriangularLower,
        Accum::Replace,
        a.transpose(),
        BlockStructure::Rectangular,
        a,
        BlockStructure::Rectangular,
        1.0,
        Par::Seq,
    );
    if nonzero {
        for (i, s) in sigma_nz.iter().enumerate() {
            g[(i, i)] += m as f64 * (s * s);
        }
    } else {
        let lam = m as f64 * sigma * sigma;
        for i in 0..n {
            g[(i, i)] += lam;
        }
    }
    if cancelled() {
        clear_upper_simd_state();
        return Err(SolveStop::Cancelled);
    }
    let mut buf = MemBuffer::new(
        faer::linalg::cholesky::llt::factor::cholesky_in_place_scratch::<f64>(
            n,
            Par::Seq,
            Default::default(),
        ),
    );
    faer::linalg::cholesky::llt::factor::cholesky_in_place(
        g.as_mut(),
        Default::default(),
        Par::Seq,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .map_err(|e| {
        clear_upper_simd_state();
        SolveStop::Failed(format!(
            "{e:?} (sigma = {sigma}, max activity = {max_a} Hz)"
        ))
    })?;
    if cancelled() {
        clear_upper_simd_state();
        return Err(SolveStop::Cancelled);
    }
    let total: usize = widths.iter().sum();
    let mut y = Mat::<f64>::zeros(m, total);
    let mut col = 0;
    for (t, &w) in targets.iter().zip(widths) {
        for i in 0..m {
            for k in 0..w {
                y[(i, col + k)] = t[i * w + k];
            }
        }
        col += w;
    }
    let mut x = Mat::<f64>::zeros(n, total);
    faer::linalg::matmul::matmul(
        x.as_mut(),
        Accum::Replace,
        a.transpose(),
        y.as_ref(),
        1.0,
        Par::Seq,
    );
    let mut sbuf = MemBuffer::new(
        faer::linalg::cholesky::llt::solve::solve_in_place_scratch::<f64>(n, total, Par::Seq),
    );
    faer::linalg::cholesky::llt::solve::solve_in_place(
        g.as_ref(),
        x.as_mut(),
        Par::Seq,
        MemStack::new(&mut sbuf),
    );
    // residuals
    let mut resid = y.clone();
    faer::linalg::matmul::matmul(resid.as_mut(), Accum::Add, a, x.as_ref(), -1.0, Par::Seq);
    clear_upper_simd_state();
    let mut out = Vec::with_capacity(widths.len());
    let mut col = 0;
    for &w in widths {
        let mut dec = vec![0.0; n * w];
        for j in 0..n {
            for k in 0..w {
                dec[j * w + k] = x[(j, col + k)];
            }
        }
        let rmses = (0..w)
            .map(|k| ((0..m).map(|i| resid[(i, col + k)].powi(2)).sum::<f64>() / m as f64).sqrt())
            .collect();
        out.push((dec, rmses));
        col += w;
    }
    Ok(out)
}

/// Solves every decode job of one ensemble, through the cache where possible. Jobs with given
/// decoders take them as they are; the others are grouped by solver, regularisation and eval
/// points, and each group shares one activity matrix and one factorisation.
pub(crate) fn solve_ensemble(
    ens: &BuiltEnsemble,
    jobs: &mut [DecodeJob],
    cache: Option<&DecoderCache>,
    cancelled: &dyn Fn() -> bool,
) -> Result<(usize, usize, f64), BuildError> {
    let base = ensemble_key(ens);
    let n = ens.n_neurons;
    let mut keys = Vec::with_capacity(jobs.len());
    let mut missing = Vec::new();
    let mut hits = 0;
    for (k, job) in jobs.iter_mut().enumerate() {
        if let Solver::Given(dec) = &job.solver {
            job.decoders = dec.clone();
            job.rmses = Vec::new();
            keys.push([0; 32]);
            continue;
        }
        compute_targets(ens, job)?;
        let mut h = base.clone();
        let reg = match job.solver {
            Solver::LstsqL2 { reg } | Solver::LstsqL2nz { reg } => reg,
            Solver::Given(_) => unreachable!("handled above"),
        };
        h.f64s(&[reg]).u64(job.fsize as u64).f64s(&job.targets);
        // (the plain LstsqL2 key over the ensemble's eval points is unchanged from before)
        if matches!(job.solver, Solver::LstsqL2nz { .. }) {
            h.str("LstsqL2nz");
        }
        if let Some(p) = &job.eval_points {
            h.str("eval_points").f64s(p);
        }
        let key = h.finish();
        // an entry holds the n × fsize decoders followed by one row of rmses
        let cached = cache.and_then(|c| c.get(&key, n + 1, job.fsize));
        match cached {
            Some(mut data) => {
                job.rmses = data.split_off(n * job.fsize);
                job.decoders = data;
                hits += 1;
            }
            None => missing.push(k),
        }
        keys.push(key);
    }
    if missing.is_empty() {
        return Ok((hits, 0, 0.0));
    }
    let t0 = Instant::now();
    // groups of missing jobs that share the activity matrix and the factorisation
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for &k in &missing {
        let same = |g: &Vec<usize>| {
            let j0 = &jobs[g[0]];
            j0.solver == jobs[k].solver && j0.eval_points == jobs[k].eval_points
        };
        match groups.iter_mut().find(|g| same(g)) {
            Some(g) => g.push(k),
            None => groups.push(vec![k]),
        }
    }
    // the ensemble's own activities, computed once if some group needs them
    let mut own: Option<Mat<f64>> = None;
    for group in groups {
        let j0 = &jobs[group[0]];
        let (reg, nonzero) = match j0.solver {
            Solver::LstsqL2 { reg } => (reg, false),
            Solver::LstsqL2nz { reg } => (reg, true),
            Solver::Given(_) => unreachable!("given decoders are not solved"),
        };
        let conn_a;
        let a = match &j0.eval_points {
            Some(p) => {
                conn_a = activities_at(ens, p);
                &conn_a
            }
            None => own.get_or_insert_with(|| activities(ens)),
        };
        if (0..a.ncols()).all(|j| (0..a.nrows()).all(|i| a[(i, j)] == 0.0)) {
            return Err(BuildError::SolverFailed {
                object: j0.owner.clone(),
                reason: format!(
                    "the 'activities' matrix is all zero for {}: no eval point lies in any \
                     neuron's firing range",
                    ens.name
                ),
            });
        }
        let targets: Vec<&[f64]> = group.iter().map(|&k| jobs[k].targets.as_slice()).collect();
        let widths: Vec<usize> = group.iter().map(|&k| jobs[k].fsize).collect();
        let solved = lstsq_l2_cancellable(a.as_ref(), &targets, &widths, reg, nonzero, cancelled)
            .map_err(|e| match e {
            SolveStop::Failed(reason) => BuildError::SolverFailed {
                object: ens.name.clone(),
                reason,
            },
            SolveStop::Cancelled => BuildError::Cancelled,
        })?;
        for (&k, (dec, rmses)) in group.iter().zip(solved) {
            if let Some(c) = cache {
                let mut data = dec.clone();
                data.extend_from_slice(&rmses);
                // best effort: a failed write only costs a later recompute
                let _ = c.put(&keys[k], n + 1, jobs[k].fsize, &data);
            }
            jobs[k].decoders = dec;
            jobs[k].rmses = rmses;
        }
    }
    Ok((hits, missing.len(), t0.elapsed().as_secs_f64()))
}

/// The decoder solves, one task per ensemble (each solve sequential: the same bits for any
/// thread count), through the cache where possible.
pub(crate) fn solve_all(
    ensembles: &[BuiltEnsemble],
    jobs: &mut [Vec<DecodeJob>],
    opts: &BuildOptions,
) -> Result<BuildStats, BuildError> {
    let cache = match &opts.cache {
        CachePolicy::Disabled => None,
        CachePolicy::FromEnv => DecoderCache::from_env(),
        CachePolicy::Dir(d) => Some(DecoderCache::new(d)),
    };
    let total_jobs = jobs.iter().filter(|j| !j.is_empty()).count();
    let done = AtomicUsize::new(0);
    let results: Vec<(usize, usize, f64)> = jobs
        .par_iter_mut()
        .enumerate()
        .with_max_len(1)
        .map(|(e, js)| {
            if js.is_empty() {
                return Ok((0, 0, 0.0));
            }
            if opts.cancelled() {
                return Err(BuildError::Cancelled);
            }
            let r = solve_ensemble(&ensembles[e], js, cache.as_ref(), &|| opts.cancelled())?;
            let k = done.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(p) = &opts.progress {
                p(k, total_jobs);
            }
            Ok(r)
        })
        .collect::<Result<_, BuildError>>()?;
    let mut stats = BuildStats::default();
    for (h, m, s) in results {
        stats.cache_hits += h;
        stats.cache_misses += m;
        stats.solve_s += s;
    }
    Ok(stats)
}
