//! The build step (reference note A.2, A.3, A.6): turns a [`Network`] description into a
//! [`Model`] of plain arrays — gains, biases, encoders, eval points, factored decoders with the
//! transform folded in, filter coefficients and the step schedule — that any backend can run.

use crate::cache::{DecoderCache, KeyHasher};
use crate::cpu::CpuFeatures;
use crate::error::BuildError;
use crate::network::*;
use crate::neurons::NeuronType;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::matmul::triangular::BlockStructure;
use faer::{Accum, Mat, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Where decoder solves are cached.
#[derive(Debug, Clone, Default)]
pub enum CachePolicy {
    /// Use [`DecoderCache::from_env`] (default location unless `SCPG_NO_DECODER_CACHE` is set).
    #[default]
    FromEnv,
    /// Never read or write a cache.
    Disabled,
    /// Use this cache.
    Dir(std::path::PathBuf),
}

/// Progress callback of the build: (ensembles solved, ensembles to solve).
pub type ProgressFn = Arc<dyn Fn(usize, usize) + Send + Sync>;

/// Options of the build step.
#[derive(Clone, Default)]
pub struct BuildOptions {
    /// Decoder cache policy.
    pub cache: CachePolicy,
    /// Called after each ensemble's decoders are solved.
    pub progress: Option<ProgressFn>,
}

/// Wall-clock timings and counters of a build.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BuildStats {
    /// Total build time in seconds.
    pub total_s: f64,
    /// Time spent computing activities, Gram matrices and Cholesky solves, in seconds (summed over threads).
    pub solve_s: f64,
    /// Decoder solves served from the cache.
    pub cache_hits: usize,
    /// Decoder solves computed.
    pub cache_misses: usize,
}

/// A built ensemble: every per-neuron array the simulator needs.
#[derive(Debug, Clone)]
pub struct BuiltEnsemble {
    /// Display name.
    pub name: String,
    /// Neurons (0 for Direct).
    pub n_neurons: usize,
    /// Represented dimensions.
    pub dimensions: usize,
    /// Radius.
    pub radius: f64,
    /// Neuron model; `None` for Direct mode.
    pub neuron: Option<Arc<dyn NeuronType>>,
    /// Gains (n).
    pub gain: Vec<f64>,
    /// Biases (n).
    pub bias: Vec<f64>,
    /// Unit encoders, row-major n × d.
    pub encoders: Vec<f64>,
    /// `gain_i · e_i / radius`, row-major n × d.
    pub scaled_encoders: Vec<f64>,
    /// Eval points scaled by the radius, row-major m × d.
    pub eval_points: Vec<f64>,
    /// Initial voltages (n).
    pub initial_voltage: Vec<f64>,
    /// Seed of this ensemble's parameter stream.
    pub seed: u64,
    /// True if some connection targets `.neurons` of this ensemble.
    pub has_neuron_input: bool,
}

/// Where a connection's value comes from.
#[derive(Clone)]
pub enum Source {
    /// Decoded from a neural ensemble's activity: `weights` is row-major `n_pre × size_out`
    /// (row i = T·d_i, the transform folded into neuron i's decoder).
    Decoded {
        /// Pre ensemble index.
        ens: usize,
        /// Folded decoders, one row per pre neuron.
        weights: Vec<f64>,
    },
    /// A vector signal: `T · f(signal[slice])`.
    Value {
        /// The signal.
        signal: Signal,
        /// Slice of the signal.
        slice: Range<usize>,
        /// Optional function (output size, function).
        function: Option<(usize, VectorFn)>,
        /// Transform applied to the function output.
        transform: Transform,
    },
}

/// A vector signal of the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// Output of node i.
    NodeOut(usize),
    /// Input (= output) of Direct ensemble i.
    DirectEns(usize),
    /// Spike vector (height amplitude/dt) or rates of ensemble i.
    Neurons(usize),
}

/// Where a connection's value goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    /// Added into ensemble i's input vector at these dimensions.
    EnsembleIn(usize, Range<usize>),
    /// Added into node i's input at these indices.
    NodeIn(usize, Range<usize>),
    /// Multiplied by the post gains and added into these neurons' currents.
    NeuronsIn(usize, Range<usize>),
    /// Added as is into all of ensemble i's neuron currents (full weight matrices).
    Currents(usize),
}

/// A built connection.
#[derive(Clone)]
pub struct BuiltConnection {
    /// Display name.
    pub name: String,
    /// Value source.
    pub source: Source,
    /// Value sink.
    pub sink: Sink,
    /// Size of the value.
    pub size_out: usize,
    /// Lowpass coefficient a = e^{-dt/τ} (ZOH), or `None` for `synapse=None`.
    pub filter_a: Option<f64>,
    /// RMS decoding error per function output over the eval points (decoded sources only).
    pub solver_rmses: Vec<f64>,
}

/// What a built probe records.
#[derive(Clone)]
pub enum ProbeSource {
    /// Decoded value of neural ensemble `ens` with its own decoders (`n × width`).
    Decoded {
        /// Ensemble index.
        ens: usize,
        /// Decoders, row-major n × width.
        weights: Vec<f64>,
    },
    /// A signal (node output, Direct ensemble value, neuron output).
    Signal(Signal),
    /// An ensemble's input vector.
    EnsembleInput(usize),
    /// Neuron voltages of an ensemble.
    Voltage(usize),
    /// Total neuron currents of an ensemble (bias included).
    Current(usize),
}

/// A built probe.
#[derive(Clone)]
pub struct BuiltProbe {
    /// Display name.
    pub name: String,
    /// Recorded source.
    pub source: ProbeSource,
    /// Slice of the source recorded.
    pub slice: Range<usize>,
    /// Lowpass coefficient, or `None`.
    pub filter_a: Option<f64>,
    /// Sampling period in steps (1 = every step).
    pub period_steps: f64,
    /// Keep every row, or only the latest.
    pub keep_history: bool,
}

/// A built model: plain arrays plus the step schedule.
#[derive(Clone)]
pub struct Model {
    /// Time step in seconds.
    pub dt: f64,
    /// Master seed the per-object seeds were drawn from.
    pub seed: u64,
    /// Ensembles, in description order.
    pub ensembles: Vec<BuiltEnsemble>,
    /// Nodes, in description order.
    pub nodes: Vec<Node>,
    /// Connections, in description order.
    pub connections: Vec<BuiltConnection>,
    /// Probes, in description order.
    pub probes: Vec<BuiltProbe>,
    /// Objects in dependency order of the `synapse=None` graph, grouped in levels; an object id
    /// is an ensemble index, or `n_ensembles + node index`.
    pub levels: Vec<Vec<usize>>,
    /// Build statistics.
    pub stats: BuildStats,
    /// The CPU features the step's kernels may use (detected once at build; narrow it, e.g.
    /// to [`CpuFeatures::portable`], to run another kernel variant: same bits).
    pub cpu: CpuFeatures,
}

impl Model {
    /// Total neurons.
    pub fn n_neurons(&self) -> usize {
        self.ensembles.iter().map(|e| e.n_neurons).sum()
    }
}

/// Nengo's default number of eval points: `max(clip(500 d, 750, 2500), 2 n)`.
pub fn default_n_eval_points(n_neurons: usize, dims: usize) -> usize {
    (500 * dims).clamp(750, 2500).max(2 * n_neurons)
}

fn invalid(object: &str, field: &str, value: impl std::fmt::Display, allowed: &str) -> BuildError {
    BuildError::InvalidParameter {
        object: object.to_string(),
        field: field.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

fn resolve_slice(
    object: &str,
    slice: &Option<Range<usize>>,
    size: usize,
) -> Result<Range<usize>, BuildError> {
    match slice {
        None => Ok(0..size),
        Some(r) if r.start <= r.end && r.end <= size => Ok(r.clone()),
        Some(r) => Err(BuildError::SliceOutOfRange {
            object: object.to_string(),
            start: r.start,
            end: r.end,
            size,
        }),
    }
}

fn filter_coef(object: &str, s: &Synapse, dt: f64) -> Result<Option<f64>, BuildError> {
    match s {
        Synapse::None => Ok(None),
        Synapse::Lowpass(tau) => {
            if !(tau.is_finite() && *tau >= 0.0) {
                return Err(invalid(object, "synapse tau", tau, "finite, >= 0 s"));
            }
            Ok(Some(if *tau == 0.0 { 0.0 } else { (-dt / tau).exp() }))
        }
    }
}

/// Checks a function output: right length, finite.
pub(crate) fn check_output(y: &[f64], expected: usize) -> Result<(), String> {
    if y.len() != expected {
        return Err(format!("returned {} values, expected {expected}", y.len()));
    }
    if let Some((i, v)) = y.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(format!("returned non-finite value {v} at index {i}"));
    }
    Ok(())
}

fn transform_shape(object: &str, t: &Transform, fsize: usize) -> Result<usize, BuildError> {
    match t {
        Transform::Identity => Ok(fsize),
        Transform::Scalar(s) => {
            if !s.is_finite() {
                return Err(invalid(object, "transform", s, "finite"));
            }
            Ok(fsize)
        }
        Transform::Dense { rows, cols, data } => {
            if data.len() != rows * cols {
                return Err(BuildError::DimensionMismatch {
                    object: object.to_string(),
                    what: "dense transform entries (rows x cols)".into(),
                    expected: rows * cols,
                    got: data.len(),
                });
            }
            if *cols != fsize {
                return Err(BuildError::DimensionMismatch {
                    object: object.to_string(),
                    what: "transform columns vs function output size".into(),
                    expected: fsize,
                    got: *cols,
                });
            }
            if let Some(v) = data.iter().find(|v| !v.is_finite()) {
                return Err(invalid(object, "transform entry", v, "finite"));
            }
            Ok(*rows)
        }
    }
}

/// Applies a transform to `x`, writing `out` (len = transform rows).
pub fn apply_transform(t: &Transform, x: &[f64], out: &mut [f64]) {
    match t {
        Transform::Identity => out.copy_from_slice(x),
        Transform::Scalar(s) => {
            for (o, v) in out.iter_mut().zip(x) {
                *o = s * v;
            }
        }
        Transform::Dense { cols, data, .. } => {
            for (o, row) in out.iter_mut().zip(data.chunks_exact((*cols).max(1))) {
                *o = row.iter().zip(x).map(|(a, b)| a * b).sum();
            }
            if *cols == 0 {
                out.fill(0.0);
            }
        }
    }
}

/// Per-object seeds drawn from the master seed in Nengo's object-type order (note A.6):
/// connections, ensembles, nodes, probes; each draw happens even when the object has its own seed.
struct Seeds {
    ensembles: Vec<u64>,
}

fn draw_seeds(net: &Network, seed: u64) -> Seeds {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in &net.connections {
        let _: u64 = rng.random();
    }
    let ensembles = net
        .ensembles
        .iter()
        .map(|e| {
            let s: u64 = rng.random();
            e.seed.unwrap_or(s)
        })
        .collect();
    Seeds { ensembles }
}

fn build_ensemble(e: &Ensemble, name: String, seed: u64) -> Result<BuiltEnsemble, BuildError> {
    let obj = name.as_str();
    if e.dimensions == 0 {
        return Err(invalid(obj, "dimensions", 0, ">= 1"));
    }
    if !(e.radius.is_finite() && e.radius > 0.0) {
        return Err(invalid(obj, "radius", e.radius, "finite, > 0"));
    }
    let d = e.dimensions;
    let neuron = match &e.neuron_type {
        NeuronModel::Direct => {
            return Ok(BuiltEnsemble {
                name,
                n_neurons: 0,
                dimensions: d,
                radius: e.radius,
                neuron: None,
                gain: vec![],
                bias: vec![],
                encoders: vec![],
                scaled_encoders: vec![],
                eval_points: vec![],
                initial_voltage: vec![],
                seed,
                has_neuron_input: false,
            })
        }
        NeuronModel::Neural(t) => t.clone(),
    };
    if let Err((field, value, allowed)) = neuron.check_parameters() {
        return Err(invalid(
            obj,
            &format!("neuron_type {}: {field}", neuron.name()),
            value,
            allowed,
        ));
    }
    let n = e.n_neurons;
    if n == 0 {
        return Err(invalid(obj, "n_neurons", 0, ">= 1"));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = e
        .n_eval_points
        .unwrap_or_else(|| default_n_eval_points(n, d));
    if m == 0 {
        return Err(invalid(obj, "n_eval_points", 0, ">= 1"));
    }
    let eval_unit = match &e.eval_points {
        crate::dists::Dist::Explicit(v) if e.n_eval_points.is_none() => {
            if v.len() % d != 0 || v.is_empty() {
                return Err(BuildError::DimensionMismatch {
                    object: name.clone(),
                    what: "explicit eval_points length (multiple of dimensions)".into(),
                    expected: d * (v.len() / d).max(1),
                    got: v.len(),
                });
            }
            v.clone()
        }
        dist => dist
            .sample_vectors(m, d, &mut rng)
            .map_err(|msg| invalid(obj, "eval_points", dist.describe(), &msg))?,
    };
    if let Some(v) = eval_unit.iter().find(|v| !v.is_finite()) {
        return Err(invalid(obj, "eval_points", v, "finite values"));
    }
    let eval_points: Vec<f64> = eval_unit.iter().map(|x| x * e.radius).collect();
    let mut encoders = e
        .encoders
        .sample_vectors(n, d, &mut rng)
        .map_err(|msg| invalid(obj, "encoders", e.encoders.describe(), &msg))?;
    for i in 0..n {
        let row = &mut encoders[i * d..(i + 1) * d];
        let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(invalid(
                obj,
                &format!("encoders[{i}]"),
                format!("{row:?}"),
                "non-zero, finite rows",
            ));
        }
        row.iter_mut().for_each(|v| *v /= norm);
    }
    let max_rates = e
        .max_rates
        .sample_scalars(n, &mut rng)
        .map_err(|msg| invalid(obj, "max_rates", e.max_rates.describe(), &msg))?;
    let intercepts = e
        .intercepts
        .sample_scalars(n, &mut rng)
        .map_err(|msg| invalid(obj, "intercepts", e.intercepts.describe(), &msg))?;
    let (gain, bias) = match (&e.gain, &e.bias) {
        (Some(g), Some(b)) => {
            if g.len() != n || b.len() != n {
                return Err(BuildError::DimensionMismatch {
                    object: name.clone(),
                    what: "explicit gain/bias length vs n_neurons".into(),
                    expected: n,
                    got: if g.len() != n { g.len() } else { b.len() },
                });
            }
            if let Some((i, v)) = g
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && **v > 0.0))
            {
                return Err(invalid(obj, &format!("gain[{i}]"), v, "finite, > 0"));
            }
            if let Some((i, v)) = b.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(invalid(obj, &format!("bias[{i}]"), v, "finite"));
            }
            (g.clone(), b.clone())
        }
        (None, None) => {
            let limit = neuron.max_rate_limit_hz();
            let mut gain = Vec::with_capacity(n);
            let mut bias = Vec::with_capacity(n);
            for i in 0..n {
                let (mr, c) = (max_rates[i], intercepts[i]);
                let ok_rate = mr.is_finite() && mr > 0.0 && limit.is_none_or(|l| mr < l);
                if !ok_rate {
                    let allowed = match limit {
                        Some(l) => format!("0 < max_rate < 1/tau_ref = {l} Hz"),
                        None => "finite, > 0 Hz".into(),
                    };
                    return Err(invalid(obj, &format!("max_rates[{i}]"), mr, &allowed));
                }
                if !(c.is_finite() && c < 1.0) {
                    return Err(invalid(obj, &format!("intercepts[{i}]"), c, "finite, < 1"));
                }
                let (g, b) = neuron.gain_bias(mr, c);
                if !(g.is_finite() && g > 0.0 && b.is_finite()) {
                    return Err(invalid(
                        obj,
                        &format!("max_rates[{i}]/intercepts[{i}]"),
                        format!("{mr} Hz / {c}"),
                        "values giving a finite gain > 0",
                    ));
                }
                gain.push(g);
                bias.push(b);
            }
            (gain, bias)
        }
        _ => {
            return Err(invalid(
                obj,
                "gain/bias",
                "only one given",
                "both gain and bias, or neither",
            ))
        }
    };
    let scaled_encoders: Vec<f64> = (0..n * d)
        .map(|k| encoders[k] * gain[k / d] / e.radius)
        .collect();
    let mut vrng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(1));
    let initial_voltage = e
        .initial_voltage
        .sample_scalars(n, &mut vrng)
        .map_err(|msg| invalid(obj, "initial_voltage", e.initial_voltage.describe(), &msg))?;
    Ok(BuiltEnsemble {
        name,
        n_neurons: n,
        dimensions: d,
        radius: e.radius,
        neuron: Some(neuron),
        gain,
        bias,
        encoders,
        scaled_encoders,
        eval_points,
        initial_voltage,
        seed,
        has_neuron_input: false,
    })
}

/// One decoder solve asked of an ensemble: targets over its eval points.
struct DecodeJob {
    owner: String,
    slice: Range<usize>,
    function: Option<(usize, VectorFn)>,
    reg: f64,
    /// Filled in: m × fsize targets.
    targets: Vec<f64>,
    fsize: usize,
    /// Filled in: decoders n × fsize, and rmses.
    decoders: Vec<f64>,
    rmses: Vec<f64>,
}

fn compute_targets(ens: &BuiltEnsemble, job: &mut DecodeJob) -> Result<(), BuildError> {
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

fn ensemble_key(ens: &BuiltEnsemble) -> KeyHasher {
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

/// Nengo's `LstsqL2` with a Cholesky solve (note A.3): `σ = reg·max(A)`,
/// `(AᵀA + m σ² I) X = AᵀY`. Returns X (n × d, row-major) and the RMS error per target column.
/// Sequential (deterministic); the Gram matrix is factored once for all right-hand sides.
pub fn lstsq_l2(
    a: faer::MatRef<'_, f64>,
    targets: &[&[f64]],
    widths: &[usize],
    reg: f64,
) -> Result<Vec<Solved>, String> {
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
        format!("{e:?} (sigma = {sigma}, max activity = {max_a} Hz)")
    })?;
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
fn solve_ensemble(
    ens: &BuiltEnsemble,
    jobs: &mut [DecodeJob],
    cache: Option<&DecoderCache>,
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
        let solved = lstsq_l2(a.as_ref(), &targets, &widths, reg).map_err(|reason| {
            BuildError::SolverFailed {
                object: ens.name.clone(),
                reason,
            }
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

/// Size of the vector an endpoint exposes, and its display name.
fn endpoint_size(net: &Network, t: &Target) -> Result<usize, BuildError> {
    match t {
        Target::Ensemble(e) => {
            net.ensembles
                .get(e.0)
                .map(|x| x.dimensions)
                .ok_or(BuildError::UnknownHandle {
                    kind: "ensemble",
                    index: e.0,
                })
        }
        Target::Neurons(e) => {
            let x = net.ensembles.get(e.0).ok_or(BuildError::UnknownHandle {
                kind: "ensemble",
                index: e.0,
            })?;
            Ok(match x.neuron_type {
                NeuronModel::Direct => 0,
                NeuronModel::Neural(_) => x.n_neurons,
            })
        }
        Target::Node(n) => {
            net.nodes
                .get(n.0)
                .map(|x| x.size_out())
                .ok_or(BuildError::UnknownHandle {
                    kind: "node",
                    index: n.0,
                })
        }
    }
}

/// Builds a model from a network description with time step `dt` (s) and master `seed`.
pub fn build(net: &Network, dt: f64, seed: u64, opts: &BuildOptions) -> Result<Model, BuildError> {
    let t_start = Instant::now();
    if !(dt.is_finite() && dt > 0.0) {
        return Err(invalid("simulator", "dt", dt, "finite, > 0 s"));
    }
    let seeds = draw_seeds(net, seed);
    let mut ensembles: Vec<BuiltEnsemble> = net
        .ensembles
        .par_iter()
        .enumerate()
        .map(|(i, e)| build_ensemble(e, net.ensemble_name(EnsembleId(i)), seeds.ensembles[i]))
        .collect::<Result<_, _>>()?;
    for (i, node) in net.nodes.iter().enumerate() {
        let name = net.node_name(NodeId(i));
        if let NodeOutput::Constant(v) = &node.output {
            check_output(v, v.len()).map_err(|problem| BuildError::BadFunction {
                object: name.clone(),
                problem,
            })?;
        }
    }

    // connections: validate, classify, queue decode jobs
    let n_ens = ensembles.len();
    let mut jobs: Vec<Vec<DecodeJob>> = (0..n_ens).map(|_| Vec::new()).collect();
    // (connection index or probe index, job index in the ensemble's list)
    let mut conn_jobs: Vec<Option<(usize, usize)>> = vec![None; net.connections.len()];
    let mut conns: Vec<BuiltConnection> = Vec::with_capacity(net.connections.len());
    for (ci, (pre, post, c)) in net.connections.iter().enumerate() {
        let name = net.connection_name(ci);
        let pre_size = endpoint_size(net, &pre.target)?;
        let post_size = endpoint_size(net, &post.target)?;
        let pre_slice = resolve_slice(&name, &pre.slice, pre_size)?;
        let post_slice = resolve_slice(&name, &post.slice, post_size)?;
        if !(c.reg.is_finite() && c.reg >= 0.0) {
            return Err(invalid(&name, "reg", c.reg, "finite, >= 0"));
        }
        let fsize = match &c.function {
            Some((s, _)) => *s,
            None => pre_slice.len(),
        };
        let size_out = transform_shape(&name, &c.transform, fsize)?;
        if size_out != post_slice.len() {
            return Err(BuildError::DimensionMismatch {
                object: name,
                what: "connection output size vs post (slice) size".into(),
                expected: post_slice.len(),
                got: size_out,
            });
        }
        if let Target::Neurons(e) = pre.target {
            if pre_size == 0 {
                return Err(invalid(
                    &name,
                    "pre",
                    "Direct ensemble .neurons",
                    "a neural ensemble (Direct mode has no neurons)",
                ));
            }
            if c.function.is_some() {
                return Err(invalid(
                    &name,
                    "function",
                    "given",
                    "no function on a .neurons pre",
                ));
            }
            let _ = e;
        }
        if let Target::Neurons(_) = post.target {
            if post_size == 0 {
                return Err(invalid(
                    &name,
                    "post",
                    "Direct ensemble .neurons",
                    "a neural ensemble (Direct mode has no neurons)",
                ));
            }
        }
        if let Target::Node(nd) = post.target {
            let node = &net.nodes[nd.0];
            if node.size_in() == 0 {
                return Err(BuildError::DimensionMismatch {
                    object: name,
                    what: "post node input size".into(),
                    expected: post_slice.len(),
                    got: 0,
                });
            }
        }
        let filter_a = filter_coef(&name, &c.synapse, dt)?;
        if c.full_weights {
            let neural = |t: &Target| matches!(t, Target::Ensemble(e) if matches!(net.ensembles[e.0].neuron_type, NeuronModel::Neural(_)));
            if !(neural(&pre.target) && neural(&post.target)) {
                return Err(invalid(
                    &name,
                    "full_weights",
                    true,
                    "only between neural ensembles (not nodes, .neurons or Direct)",
                ));
            }
        }
        let sink = match post.target {
            Target::Ensemble(e) if c.full_weights => {
                ensembles[e.0].has_neuron_input = true;
                Sink::Currents(e.0)
            }
            Target::Ensemble(e) => Sink::EnsembleIn(e.0, post_slice),
            Target::Neurons(e) => {
                ensembles[e.0].has_neuron_input = true;
                Sink::NeuronsIn(e.0, post_slice)
            }
            Target::Node(n) => Sink::NodeIn(n.0, post_slice),
        };
        let source = match pre.target {
            Target::Ensemble(e) if ensembles[e.0].neuron.is_some() => {
                jobs[e.0].push(DecodeJob {
                    owner: name.clone(),
                    slice: pre_slice,
                    function: c.function.clone(),
                    reg: c.reg,
                    targets: vec![],
                    fsize,
                    decoders: vec![],
                    rmses: vec![],
                });
                conn_jobs[ci] = Some((e.0, jobs[e.0].len() - 1));
                Source::Decoded {
                    ens: e.0,
                    weights: vec![],
                }
            }
            Target::Ensemble(e) => Source::Value {
                signal: Signal::DirectEns(e.0),
                slice: pre_slice,
                function: c.function.clone(),
                transform: c.transform.clone(),
            },
            Target::Neurons(e) => Source::Value {
                signal: Signal::Neurons(e.0),
                slice: pre_slice,
                function: None,
                transform: c.transform.clone(),
            },
            Target::Node(n) => Source::Value {
                signal: Signal::NodeOut(n.0),
                slice: pre_slice,
                function: c.function.clone(),
                transform: c.transform.clone(),
            },
        };
        // functions on non-neural pres are checked once on a zero input
        if let Source::Value {
            function: Some((fs, f)),
            slice,
            ..
        } = &source
        {
            let y = f(&vec![0.0; slice.len()]);
            check_output(&y, *fs).map_err(|problem| BuildError::BadFunction {
                object: name.clone(),
                problem: format!("{problem} at zero input"),
            })?;
        }
        conns.push(BuiltConnection {
            name,
            source,
            sink,
            size_out,
            filter_a,
            solver_rmses: vec![],
        });
    }

    // probes
    let mut probe_jobs: Vec<Option<(usize, usize)>> = vec![None; net.probes.len()];
    let mut probes = Vec::with_capacity(net.probes.len());
    for (pi, p) in net.probes.iter().enumerate() {
        let name = format!("probe {pi} of {}", net.target_name(&p.target.target));
        let filter_a = filter_coef(&name, &p.synapse, dt)?;
        let period_steps = match p.sample_every {
            None => 1.0,
            Some(s) if s.is_finite() && s >= dt => s / dt,
            Some(s) => {
                return Err(invalid(
                    &name,
                    "sample_every",
                    s,
                    &format!("finite, >= dt = {dt} s"),
                ))
            }
        };
        let size = endpoint_size(net, &p.target.target)?;
        let (source, full) = match (p.target.target, p.attr) {
            (Target::Ensemble(e), ProbeAttr::Decoded) => {
                let ens = &ensembles[e.0];
                if ens.neuron.is_some() {
                    let slice = resolve_slice(&name, &p.target.slice, size)?;
                    jobs[e.0].push(DecodeJob {
                        owner: name.clone(),
                        slice: slice.clone(),
                        function: None,
                        reg: p.reg,
                        targets: vec![],
                        fsize: slice.len(),
                        decoders: vec![],
                        rmses: vec![],
                    });
                    probe_jobs[pi] = Some((e.0, jobs[e.0].len() - 1));
                    (
                        ProbeSource::Decoded {
                            ens: e.0,
                            weights: vec![],
                        },
                        slice.len(),
                    )
                } else {
                    (ProbeSource::Signal(Signal::DirectEns(e.0)), size)
                }
            }
            (Target::Ensemble(e), ProbeAttr::Input) => (ProbeSource::EnsembleInput(e.0), size),
            (Target::Node(n), ProbeAttr::Decoded) => {
                (ProbeSource::Signal(Signal::NodeOut(n.0)), size)
            }
            (Target::Neurons(e), ProbeAttr::Spikes) | (Target::Ensemble(e), ProbeAttr::Spikes)
                if ensembles[e.0].neuron.is_some() =>
            {
                (
                    ProbeSource::Signal(Signal::Neurons(e.0)),
                    ensembles[e.0].n_neurons,
                )
            }
            (Target::Neurons(e), ProbeAttr::Voltage)
            | (Target::Ensemble(e), ProbeAttr::Voltage)
                if ensembles[e.0].neuron.is_some() =>
            {
                (ProbeSource::Voltage(e.0), ensembles[e.0].n_neurons)
            }
            (Target::Neurons(e), ProbeAttr::Current)
            | (Target::Ensemble(e), ProbeAttr::Current)
                if ensembles[e.0].neuron.is_some() =>
            {
                ensembles[e.0].has_neuron_input |= false;
                (ProbeSource::Current(e.0), ensembles[e.0].n_neurons)
            }
            (t, a) => {
                return Err(invalid(
                    &name,
                    "attribute",
                    format!("{a:?}"),
                    &format!("an attribute that {} has", net.target_name(&t)),
                ))
            }
        };
        // a decoded ensemble probe's slice is applied by its decoders; others slice the source
        let slice = match source {
            ProbeSource::Decoded { .. } => 0..full,
            _ => resolve_slice(&name, &p.target.slice, full)?,
        };
        probes.push(BuiltProbe {
            name,
            source,
            slice,
            filter_a,
            period_steps,
            keep_history: p.keep_history,
        });
    }

    let levels = schedule(net, &conns, n_ens)?;

    // decoder solves, one task per ensemble (each solve sequential: same bits for any thread count)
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
            let r = solve_ensemble(&ensembles[e], js, cache.as_ref())?;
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
    // fold transforms into decoders
    for (ci, conn) in conns.iter_mut().enumerate() {
        if let Some((e, k)) = conn_jobs[ci] {
            let job = &mut jobs[e][k];
            let t = &net.connections[ci].2.transform;
            let n = ensembles[e].n_neurons;
            let mut w = vec![0.0; n * conn.size_out];
            #[allow(clippy::needless_range_loop)]
            for j in 0..n {
                apply_transform(
                    t,
                    &job.decoders[j * job.fsize..(j + 1) * job.fsize],
                    &mut w[j * conn.size_out..(j + 1) * conn.size_out],
                );
            }
            if let Sink::Currents(post) = conn.sink {
                // W_full row j = E_post[:, post_slice] · (T d_j)  (note A.3, weights=True)
                let Target::Ensemble(_) = net.connections[ci].1.target else {
                    unreachable!()
                };
                let pe = &ensembles[post];
                let ps = resolve_slice(&conn.name, &net.connections[ci].1.slice, pe.dimensions)?;
                let (np, dp) = (pe.n_neurons, pe.dimensions);
                let mut full = vec![0.0; n * np];
                for j in 0..n {
                    let wj = &w[j * conn.size_out..(j + 1) * conn.size_out];
                    for p in 0..np {
                        let row = &pe.scaled_encoders[p * dp + ps.start..p * dp + ps.end];
                        full[j * np + p] = row.iter().zip(wj).map(|(a, b)| a * b).sum();
                    }
                }
                w = full;
                conn.size_out = np;
            }
            conn.source = Source::Decoded { ens: e, weights: w };
            conn.solver_rmses = job.rmses.clone();
        }
    }
    for (pi, probe) in probes.iter_mut().enumerate() {
        if let Some((e, k)) = probe_jobs[pi] {
            probe.source = ProbeSource::Decoded {
                ens: e,
                weights: std::mem::take(&mut jobs[e][k].decoders),
            };
        }
    }
    stats.total_s = t_start.elapsed().as_secs_f64();
    Ok(Model {
        dt,
        seed,
        ensembles,
        nodes: net.nodes.clone(),
        connections: conns,
        probes,
        levels,
        stats,
        cpu: CpuFeatures::detect(),
    })
}

/// Orders objects by the `synapse=None` graph (Kahn's algorithm, longest-path levels); a cycle is
/// an algebraic loop.
fn schedule(
    net: &Network,
    conns: &[BuiltConnection],
    n_ens: usize,
) -> Result<Vec<Vec<usize>>, BuildError> {
    let n_obj = n_ens + net.nodes.len();
    let obj_of_signal = |s: &Signal| match s {
        Signal::NodeOut(n) => n_ens + n,
        Signal::DirectEns(e) | Signal::Neurons(e) => *e,
    };
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n_obj];
    let mut indeg = vec![0usize; n_obj];
    for c in conns.iter().filter(|c| c.filter_a.is_none()) {
        let from = match &c.source {
            Source::Decoded { ens, .. } => *ens,
            Source::Value { signal, .. } => obj_of_signal(signal),
        };
        let to = match &c.sink {
            Sink::EnsembleIn(e, _) | Sink::NeuronsIn(e, _) | Sink::Currents(e) => *e,
            Sink::NodeIn(n, _) => n_ens + n,
        };
        adj[from].push(to);
        indeg[to] += 1;
    }
    let mut level = vec![0usize; n_obj];
    let mut queue: Vec<usize> = (0..n_obj).filter(|&i| indeg[i] == 0).collect();
    let mut seen = 0;
    while let Some(u) = queue.pop() {
        seen += 1;
        for &v in &adj[u] {
            level[v] = level[v].max(level[u] + 1);
            indeg[v] -= 1;
            if indeg[v] == 0 {
                queue.push(v);
            }
        }
    }
    let name = |i: usize| {
        if i < n_ens {
            net.ensemble_name(EnsembleId(i))
        } else {
            net.node_name(NodeId(i - n_ens))
        }
    };
    if seen < n_obj {
        let on_loop: Vec<String> = (0..n_obj).filter(|&i| indeg[i] > 0).map(name).collect();
        return Err(BuildError::AlgebraicLoop {
            objects: on_loop.join(", "),
        });
    }
    let n_levels = level.iter().copied().max().map_or(0, |m| m + 1);
    let mut levels = vec![Vec::new(); n_levels];
    for (i, &l) in level.iter().enumerate() {
        levels[l].push(i);
    }
    Ok(levels)
}
