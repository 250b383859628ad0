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
    pub(crate) reg: f64,
    /// Filled in: m × fsize targets.
    pub(crate) targets: Vec<f64>,
    pub(crate) fsize: usize,
    /// Filled in: decoders n × fsize, and rmses.
    pub(crate) decoders: Vec<f64>,
    pub(crate) rmses: Vec<f64>,
}

pub(crate) fn compute_targets(ens: &BuiltEnsemble, job: &mut DecodeJob) -> Result<(), BuildError> {
    let d = ens.dimensions;
    let m = ens.eval_points.len() / d;
    let w = job.slice.len();
    job.targets.clear();
    job.targets.reserve(m * job.fsize);
    for i in 0..m {
        let x = &ens.eval_points[i * d + job.slice.start..i * d + job.slice.start + w];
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
    let d = ens.dimensions;
    let m = ens.eval_points.len() / d;
    let n = ens.n_neurons;
    let t = ens.neuron.as_ref().expect("neural ensemble");
    // eval points column by column, so the inner loop over eval points is contiguous
    let ep_cols: Vec<Vec<f64>> = (0..d)
        .map(|k| (0..m).map(|i| ens.eval_points[i * d + k]).collect())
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
    lstsq_l2_cancellable(a, targets, widths, reg, &|| false).map_err(|e| match e {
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

/// [`lstsq_l2`], asking `cancelled()` before the Gram matrix, before its factorisation and
/// before the solve (the same arithmetic, so the same bits).
fn lstsq_l2_cancellable(
    a: faer::MatRef<'_, f64>,
    targets: &[&[f64]],
    widths: &[usize],
    reg: f64,
    cancelled: &dyn Fn() -> bool,
) -> Result<Vec<Solved>, SolveStop> {
    if cancelled() {
        return Err(SolveStop::Cancelled);
    }
    let (m, n) = (a.nrows(), a.ncols());
    let max_a = (0..n)
        .flat_map(|j| (0..m).map(move |i| (i, j)))
        .map(|(i, j)| a[(i, j)])
        .fold(0.0_f64, f64::max);
    let sigma = reg * max_a;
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
    let lam = m as f64 * sigma * sigma;
    for i in 0..n {
        g[(i, i)] += lam;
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

/// Solves every decode job of one ensemble, through the cache where possible.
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
        compute_targets(ens, job)?;
        let mut h = base.clone();
        h.f64s(&[job.reg]).u64(job.fsize as u64).f64s(&job.targets);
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
    let a = activities(ens);
    // group the missing jobs by regularisation (each distinct reg needs its own factorisation)
    let mut regs: Vec<f64> = missing.iter().map(|&k| jobs[k].reg).collect();
    regs.sort_by(f64::total_cmp);
    regs.dedup();
    for reg in regs {
        let group: Vec<usize> = missing
            .iter()
            .copied()
            .filter(|&k| jobs[k].reg == reg)
            .collect();
        let targets: Vec<&[f64]> = group.iter().map(|&k| jobs[k].targets.as_slice()).collect();
        let widths: Vec<usize> = group.iter().map(|&k| jobs[k].fsize).collect();
        let solved = lstsq_l2_cancellable(a.as_ref(), &targets, &widths, reg, cancelled).map_err(
            |e| match e {
                SolveStop::Failed(reason) => BuildError::SolverFailed {
                    object: ens.name.clone(),
                    reason,
                },
                SolveStop::Cancelled => BuildError::Cancelled,
            },
        )?;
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
