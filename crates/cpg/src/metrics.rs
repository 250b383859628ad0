//! Gait metrics on sampled signals (uniform step dt): dominant frequency, sinusoid fits (amplitude,
//! mean, phase), intersegmental lags and wave number, left/right antiphase error, time to lock,
//! recovery after a perturbation, and signal quality against a reference.
//!
//! Methods:
//! - Frequency: Hann-windowed FFT (zero-padded ×4) for the coarse peak, refined by golden-section
//!   search first on the windowed DTFT, then on the energy explained by a least-squares sinusoid
//!   fit (which also models the negative-frequency image), so the estimate is tied neither to the
//!   FFT grid nor to the window: relative error < 1e-6 on 10 s of a clean sine of 0.3–5.5 Hz,
//!   < 0.5 % with strong noise and harmonics (see the tests).
//! - Amplitude, mean and phase: least-squares fit of m + A cos(2πf t + φ) at that frequency, which,
//!   unlike max/min or a plain mean, has no bias from a non-integer number of periods.
//! - Power above k·f0: Hann-windowed periodogram of the mean-removed signal.

use crate::model::Trace;
use crate::params::{CouplingEdge, CpgParams};
use rustfft::num_complex::Complex;
use rustfft::FftPlanner;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};
use thiserror::Error;

/// Errors of the metrics.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MetricsError {
    /// Too few samples for the metric.
    #[error("signal `{what}` has {len} samples: the metric needs at least {needed}")]
    TooShort {
        /// Which signal.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The minimum.
        needed: usize,
    },
    /// A sample is NaN or infinite.
    #[error("signal `{what}` sample {index} is not finite")]
    NonFinite {
        /// Which signal.
        what: &'static str,
        /// Sample index.
        index: usize,
    },
    /// The step or a frequency argument is not a finite positive number.
    #[error("`{what}` = {value} is invalid: expected a finite number > 0")]
    InvalidArgument {
        /// Which argument.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// Two signals that must have equal length do not.
    #[error("signals `{what}` have lengths {a} and {b}: expected equal lengths")]
    LengthMismatch {
        /// Which signals.
        what: &'static str,
        /// First length.
        a: usize,
        /// Second length.
        b: usize,
    },
    /// The signal does not oscillate (constant or no spectral peak).
    #[error("signal `{what}` does not oscillate")]
    NoOscillation {
        /// Which signal.
        what: &'static str,
    },
    /// No joint target Ψ_k oscillates: none has a fitted amplitude of [`MIN_GAIT_AMPLITUDE_RAD`]
    /// or more with a sinusoid that explains [`MIN_GAIT_FIT_SHARE`] of its variance. The CPG
    /// makes no gait, so it has no frequency, lags or wave (docs/cpg.md §8).
    #[error(
        "the CPG does not oscillate: no joint target Ψ has a fitted amplitude ≥ {threshold_rad} \
         rad with a sinusoid explaining ≥ {:.0} % of its variance (largest amplitude \
         {amplitude_rad:.3e} rad, its sinusoid explains {:.0} %): no gait",
        100.0 * MIN_GAIT_FIT_SHARE,
        100.0 * .fit_share
    )]
    NoGait {
        /// Largest fitted Ψ amplitude over the joints (rad).
        amplitude_rad: f64,
        /// Share of that joint's variance its fitted sinusoid explains (0–1).
        fit_share: f64,
        /// The amplitude threshold, [`MIN_GAIT_AMPLITUDE_RAD`] (rad).
        threshold_rad: f64,
    },
}

/// Smallest Ψ amplitude that counts as a gait (rad, 0.02 rad ≈ 1.1°): [`gait_report`] reports
/// [`MetricsError::NoGait`] unless some joint target's fitted amplitude reaches it (with a fit of
/// [`MIN_GAIT_FIT_SHARE`]). Absolute, with margin on both sides: the smallest real gait (either
/// preset at the lowest drive, d_low = 1) has Ψ amplitudes ≈ 0.17 rad, 8× more, while a CPG that
/// does not oscillate fits ≤ 0.005 rad over seconds (a decaying transient of the maths model, the
/// spike noise of a quiescent spiking CPG of 50–300 neurons per ensemble), up to ≈ 0.02 rad at
/// 10–40 neurons. docs/cpg.md §8.
pub const MIN_GAIT_AMPLITUDE_RAD: f64 = 0.02;

/// Smallest share of a joint target's variance (about its mean) that its fitted sinusoid must
/// explain to count as a gait: (A²/2) / (A²/2 + residual²) ≥ 1/2, i.e. the sinusoid's RMS is at
/// least the residual's. A gait, even a noisy spiking one, is mostly its sinusoid; spike noise
/// spreads over every frequency, so the best sinusoid explains a few per cent of it (that is
/// what keeps a short window of noise, which can fit 0.06 rad at ~150 Hz, from counting).
pub const MIN_GAIT_FIT_SHARE: f64 = 0.5;

/// Share of a signal's variance its sinusoid fit explains (0–1).
fn fit_share(s: &SineFit) -> f64 {
    let sine = 0.5 * s.amplitude * s.amplitude;
    let total = sine + s.residual_rms * s.residual_rms;
    if total > 0.0 {
        sine / total
    } else {
        0.0
    }
}

fn check(what: &'static str, s: &[f64], needed: usize) -> Result<(), MetricsError> {
    if s.len() < needed {
        return Err(MetricsError::TooShort {
            what,
            len: s.len(),
            needed,
        });
    }
    if let Some(index) = s.iter().position(|v| !v.is_finite()) {
        return Err(MetricsError::NonFinite { what, index });
    }
    Ok(())
}

fn positive(what: &'static str, value: f64) -> Result<(), MetricsError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(MetricsError::InvalidArgument { what, value })
    }
}

/// Wrap an angle to (−π, π] (rad).
pub fn wrap_pi(a: f64) -> f64 {
    let w = a - TAU * ((a + PI) / TAU).floor();
    if w <= -PI {
        w + TAU
    } else if w > PI {
        w - TAU
    } else {
        w
    }
}

/// Mean of a signal.
pub fn mean(s: &[f64]) -> f64 {
    s.iter().sum::<f64>() / s.len().max(1) as f64
}

fn hann(n: usize) -> Vec<f64> {
    if n < 2 {
        return vec![1.0; n];
    }
    (0..n)
        .map(|k| 0.5 - 0.5 * (TAU * k as f64 / (n - 1) as f64).cos())
        .collect()
}

/// |Σ_n w_n x_n e^{−i 2π f n dt}|² (the windowed DTFT power at f Hz).
fn dtft_power(xw: &[f64], dt: f64, f: f64) -> f64 {
    let (s, c) = (TAU * f * dt).sin_cos();
    let step = Complex::new(c, -s);
    let mut z = Complex::new(1.0, 0.0);
    let mut acc = Complex::new(0.0, 0.0);
    for (k, &v) in xw.iter().enumerate() {
        acc += z * v;
        z *= step;
        if k % 256 == 255 {
            // Renormalise the rotator to stop rounding drift.
            z /= z.norm();
        }
    }
    acc.norm_sqr()
}

/// Dominant frequency of a signal (Hz): FFT peak refined on the windowed DTFT (module doc).
/// Frequencies below 1.5 cycles per window are ignored (trend, not oscillation).
pub fn dominant_frequency_hz(signal: &[f64], dt_s: f64) -> Result<f64, MetricsError> {
    check("signal", signal, 16)?;
    positive("dt_s", dt_s)?;
    let n = signal.len();
    let m = mean(signal);
    let w = hann(n);
    let xw: Vec<f64> = signal.iter().zip(&w).map(|(v, w)| (v - m) * w).collect();
    if xw.iter().all(|v| v.abs() < 1e-300) {
        return Err(MetricsError::NoOscillation { what: "signal" });
    }
    let nfft = (4 * n).next_power_of_two();
    let mut buf: Vec<Complex<f64>> = xw.iter().map(|&v| Complex::new(v, 0.0)).collect();
    buf.resize(nfft, Complex::new(0.0, 0.0));
    FftPlanner::new().plan_fft_forward(nfft).process(&mut buf);
    let df = 1.0 / (nfft as f64 * dt_s);
    let t_win = n as f64 * dt_s;
    let k_min = ((1.5 / t_win) / df).ceil() as usize;
    let (mut k_best, mut p_best) = (0usize, -1.0);
    for (k, c) in buf.iter().enumerate().take(nfft / 2).skip(k_min.max(1)) {
        let p = c.norm_sqr();
        if p > p_best {
            p_best = p;
            k_best = k;
        }
    }
    if k_best == 0 || p_best <= 0.0 {
        return Err(MetricsError::NoOscillation { what: "signal" });
    }
    // Golden-section search for the maximum of the DTFT power within one padded bin.
    let (mut a, mut b) = ((k_best as f64 - 1.0) * df, (k_best as f64 + 1.0) * df);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (dtft_power(&xw, dt_s, c), dtft_power(&xw, dt_s, d));
    for _ in 0..60 {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = dtft_power(&xw, dt_s, c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = dtft_power(&xw, dt_s, d);
        }
        if (b - a) < 1e-9 * df.max(1e-12) {
            break;
        }
    }
    let f_dtft = 0.5 * (a + b);
    // The windowed peak is pulled slightly by the negative-frequency image when the window holds
    // few periods; the least-squares sinusoid fit (which models both images exactly) is not.
    // Golden-section search of the fit's explained energy within ±0.25 cycles per window.
    let half = 0.25 / t_win;
    let (mut a, mut b) = ((f_dtft - half).max(0.5 * f_dtft), f_dtft + half);
    let energy = |f: f64| lsq_sine(signal, dt_s, 0.0, f).map_or(f64::NEG_INFINITY, |(_, e)| e);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (energy(c), energy(d));
    for _ in 0..60 {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = energy(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = energy(d);
        }
        if (b - a) < 1e-10 * f_dtft {
            break;
        }
    }
    Ok(0.5 * (a + b))
}

/// Least-squares [m, b, c] of m + b cos(ωt) + c sin(ωt) and the energy it explains, Σ(fit·signal).
fn lsq_sine(signal: &[f64], dt_s: f64, t0_s: f64, frequency_hz: f64) -> Option<([f64; 3], f64)> {
    let om = TAU * frequency_hz;
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for (k, &v) in signal.iter().enumerate() {
        let t = t0_s + k as f64 * dt_s;
        let (s, c) = (om * t).sin_cos();
        let row = [1.0, c, s];
        for i in 0..3 {
            atb[i] += row[i] * v;
            for j in 0..3 {
                ata[i][j] += row[i] * row[j];
            }
        }
    }
    let sol = solve3(ata, atb)?;
    Some((sol, sol[0] * atb[0] + sol[1] * atb[1] + sol[2] * atb[2]))
}

/// A least-squares sinusoid m + A cos(2πf t + φ) with t the absolute sample time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SineFit {
    /// Frequency used (Hz).
    pub frequency_hz: f64,
    /// Amplitude A (signal units, ≥ 0).
    pub amplitude: f64,
    /// Mean m (signal units).
    pub mean: f64,
    /// Phase φ at t = 0 (rad, in (−π, π]).
    pub phase_rad: f64,
    /// RMS of the fit residual (signal units).
    pub residual_rms: f64,
}

/// Fit m + A cos(2πf t + φ) to samples at t = t0_s + n·dt_s (least squares).
pub fn fit_sine(
    signal: &[f64],
    dt_s: f64,
    t0_s: f64,
    frequency_hz: f64,
) -> Result<SineFit, MetricsError> {
    check("signal", signal, 3)?;
    positive("dt_s", dt_s)?;
    positive("frequency_hz", frequency_hz)?;
    let om = TAU * frequency_hz;
    let (sol, _) = lsq_sine(signal, dt_s, t0_s, frequency_hz)
        .ok_or(MetricsError::NoOscillation { what: "signal" })?;
    let (m, b, c) = (sol[0], sol[1], sol[2]);
    let mut ss = 0.0;
    for (k, &v) in signal.iter().enumerate() {
        let t = t0_s + k as f64 * dt_s;
        let (s, co) = (om * t).sin_cos();
        let r = v - (m + b * co + c * s);
        ss += r * r;
    }
    Ok(SineFit {
        frequency_hz,
        amplitude: b.hypot(c),
        mean: m,
        phase_rad: wrap_pi((-c).atan2(b)),
        residual_rms: (ss / signal.len() as f64).sqrt(),
    })
}

fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&a);
    let scale = a[0][0].abs().max(1e-300).powi(3);
    if !d.is_finite() || d.abs() < 1e-12 * scale {
        return None;
    }
    let mut x = [0.0; 3];
    for (col, xc) in x.iter_mut().enumerate() {
        let mut m = a;
        for r in 0..3 {
            m[r][col] = b[r];
        }
        *xc = det(&m) / d;
    }
    Some(x)
}

/// Lag of `signal` behind `reference` (rad, in (−π, π]); positive when `signal` lags.
pub fn phase_lag_rad(reference: &SineFit, signal: &SineFit) -> f64 {
    wrap_pi(reference.phase_rad - signal.phase_rad)
}

/// Gait statistics of a trace over a time window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GaitReport {
    /// Start of the window (s).
    pub t0_s: f64,
    /// End of the window (s).
    pub t1_s: f64,
    /// Mean over joints of the dominant frequency of Ψ_k (Hz).
    pub frequency_hz: f64,
    /// Dominant frequency of each Ψ_k (Hz).
    pub frequency_hz_per_joint: Vec<f64>,
    /// Fitted amplitude of each Ψ_k (rad).
    pub psi_amplitude_rad: Vec<f64>,
    /// Fitted mean of each Ψ_k (rad).
    pub psi_mean_rad: Vec<f64>,
    /// Lag of joint k behind joint 0 (s), unwrapped along the chain (positive: head leads).
    pub joint_lag_s: Vec<f64>,
    /// Lag of joint k behind joint 0 (rad), unwrapped along the chain.
    pub joint_lag_rad: Vec<f64>,
    /// Lag of joint k + 1 behind joint k (rad), each in (−π, π].
    pub neighbour_lag_rad: Vec<f64>,
    /// Waves along the body: mean neighbour lag × n_segments / 2π (1 = one full wave).
    pub wave_number: f64,
    /// Fitted amplitude of each x̂_i (state units).
    pub x_hat_amplitude: Vec<f64>,
    /// Fitted mean of each x̂_i (state units).
    pub x_hat_mean: Vec<f64>,
    /// Largest deviation from π of the left/right phase difference of x over segments (deg).
    pub antiphase_error_deg: f64,
}

/// Gait statistics of `trace` over [t0_s, t1_s) (s); [`MetricsError::NoGait`] when no joint
/// target oscillates by [`MIN_GAIT_AMPLITUDE_RAD`] (a frequency of a non-oscillating CPG would be
/// that of its noise).
pub fn gait_report(trace: &Trace, t0_s: f64, t1_s: f64) -> Result<GaitReport, MetricsError> {
    let r = trace.range(t0_s, t1_s);
    let n_j = trace.psi_rad.len();
    let n_o = trace.x.len();
    if r.len() < 16 {
        return Err(MetricsError::TooShort {
            what: "trace window",
            len: r.len(),
            needed: 16,
        });
    }
    let dt = trace.dt_s;
    let t_start = trace.time_s[r.start];
    let mut freqs = Vec::with_capacity(n_j);
    for k in 0..n_j {
        freqs.push(dominant_frequency_hz(&trace.psi_rad[k][r.clone()], dt)?);
    }
    let f = mean(&freqs);
    let fits: Vec<SineFit> = (0..n_j)
        .map(|k| fit_sine(&trace.psi_rad[k][r.clone()], dt, t_start, f))
        .collect::<Result<_, _>>()?;
    let gait = fits
        .iter()
        .any(|s| s.amplitude >= MIN_GAIT_AMPLITUDE_RAD && fit_share(s) >= MIN_GAIT_FIT_SHARE);
    if !gait {
        let largest = fits
            .iter()
            .max_by(|a, b| a.amplitude.total_cmp(&b.amplitude));
        return Err(MetricsError::NoGait {
            amplitude_rad: largest.map_or(0.0, |s| s.amplitude),
            fit_share: largest.map_or(0.0, fit_share),
            threshold_rad: MIN_GAIT_AMPLITUDE_RAD,
        });
    }
    let neighbour: Vec<f64> = (1..n_j)
        .map(|k| phase_lag_rad(&fits[k - 1], &fits[k]))
        .collect();
    let mut joint_lag_rad = vec![0.0; n_j];
    for k in 1..n_j {
        joint_lag_rad[k] = joint_lag_rad[k - 1] + neighbour[k - 1];
    }
    let joint_lag_s = joint_lag_rad.iter().map(|l| l / (TAU * f)).collect();
    let wave_number = if neighbour.is_empty() {
        0.0
    } else {
        mean(&neighbour) * n_j as f64 / TAU
    };
    let xh: Vec<SineFit> = (0..n_o)
        .map(|i| fit_sine(&trace.x_hat[i][r.clone()], dt, t_start, f))
        .collect::<Result<_, _>>()?;
    let xf: Vec<SineFit> = (0..n_o)
        .map(|i| fit_sine(&trace.x[i][r.clone()], dt, t_start, f))
        .collect::<Result<_, _>>()?;
    let antiphase_error_deg = (0..n_o / 2)
        .map(|k| (PI - phase_lag_rad(&xf[2 * k], &xf[2 * k + 1]).abs()).to_degrees())
        .fold(0.0, f64::max);
    Ok(GaitReport {
        t0_s,
        t1_s,
        frequency_hz: f,
        frequency_hz_per_joint: freqs,
        psi_amplitude_rad: fits.iter().map(|s| s.amplitude).collect(),
        psi_mean_rad: fits.iter().map(|s| s.mean).collect(),
        joint_lag_s,
        joint_lag_rad,
        neighbour_lag_rad: neighbour,
        wave_number,
        x_hat_amplitude: xh.iter().map(|s| s.amplitude).collect(),
        x_hat_mean: xh.iter().map(|s| s.mean).collect(),
        antiphase_error_deg,
    })
}

/// Per sample, the largest phase-lock error over the coupling edges (rad):
/// max_edges |wrap(θ_j − θ_i − Φ_ij)| with θ = atan2(y, x) of the represented state.
pub fn lock_error_series(trace: &Trace, edges: &[CouplingEdge]) -> Result<Vec<f64>, MetricsError> {
    let n = trace.x.len().min(trace.y.len());
    if let Some(e) = edges.iter().find(|e| e.receiver >= n || e.sender >= n) {
        return Err(MetricsError::InvalidArgument {
            what: "coupling edge oscillator (trace has fewer oscillators)",
            value: e.receiver.max(e.sender) as f64,
        });
    }
    Ok((0..trace.len())
        .map(|t| {
            edges
                .iter()
                .map(|e| {
                    let ti = trace.y[e.receiver][t].atan2(trace.x[e.receiver][t]);
                    let tj = trace.y[e.sender][t].atan2(trace.x[e.sender][t]);
                    wrap_pi(tj - ti - e.phase_rad).abs()
                })
                .fold(0.0, f64::max)
        })
        .collect())
}

/// The lock-error series of a trace for the topology of `params` (rad).
pub fn lock_error_for(trace: &Trace, params: &CpgParams) -> Result<Vec<f64>, MetricsError> {
    lock_error_series(trace, &params.coupling_edges())
}

/// Time (s) after `from_s` at which `error` falls to ≤ `tol` and stays there to the end of the
/// series; `None` if it is above `tol` at the last sample. `time_s` are the sample times.
pub fn time_to_settle(time_s: &[f64], error: &[f64], tol: f64, from_s: f64) -> Option<f64> {
    if error.is_empty() || error.len() != time_s.len() || *error.last()? > tol {
        return None;
    }
    let start = time_s.partition_point(|&t| t < from_s);
    // Include the sample just before `from_s`: the error is only known at samples.
    let last_bad = (start.saturating_sub(1)..error.len())
        .rev()
        .find(|&k| error[k] > tol);
    let settle_t = match last_bad {
        None => from_s,
        Some(k) => time_s[k + 1].max(from_s),
    };
    Some((settle_t - from_s).max(0.0))
}

/// Time to lock from the start of a run (s): [`time_to_settle`] of the lock error from t = 0;
/// `Ok(None)` when the run ends unlocked.
pub fn time_to_lock(
    trace: &Trace,
    params: &CpgParams,
    tol_rad: f64,
) -> Result<Option<f64>, MetricsError> {
    Ok(time_to_settle(
        &trace.time_s,
        &lock_error_for(trace, params)?,
        tol_rad,
        0.0,
    ))
}

/// Recovery time after a perturbation that ended at `end_s` (s): time until the lock error is
/// back within `tol_rad` for good; `Ok(None)` when the run ends unlocked.
pub fn recovery_time(
    trace: &Trace,
    params: &CpgParams,
    end_s: f64,
    tol_rad: f64,
) -> Result<Option<f64>, MetricsError> {
    Ok(time_to_settle(
        &trace.time_s,
        &lock_error_for(trace, params)?,
        tol_rad,
        end_s,
    ))
}

/// RMS of (signal − reference) over an index range (signal units).
pub fn rms_difference(
    signal: &[f64],
    reference: &[f64],
    range: std::ops::Range<usize>,
) -> Result<f64, MetricsError> {
    if signal.len() != reference.len() {
        return Err(MetricsError::LengthMismatch {
            what: "signal, reference",
            a: signal.len(),
            b: reference.len(),
        });
    }
    if range.is_empty() || range.end > signal.len() {
        return Err(MetricsError::TooShort {
            what: "signal",
            len: signal.len(),
            needed: range.end.max(1),
        });
    }
    let n = range.len() as f64;
    Ok((range
        .map(|k| (signal[k] - reference[k]).powi(2))
        .sum::<f64>()
        / n)
        .sqrt())
}

/// Disturbance of oscillator i of `trace` relative to an unperturbed `reference` run over an
/// index range: RMS of the distance between their (x, y) states (state units). Unlike a
/// difference of x alone it does not depend on where in its cycle the oscillator is.
pub fn state_disturbance(
    trace: &Trace,
    reference: &Trace,
    oscillator: usize,
    range: std::ops::Range<usize>,
) -> Result<f64, MetricsError> {
    let n = trace.len().min(reference.len());
    if oscillator >= trace.x.len() || oscillator >= reference.x.len() {
        return Err(MetricsError::InvalidArgument {
            what: "oscillator",
            value: oscillator as f64,
        });
    }
    if range.is_empty() || range.end > n {
        return Err(MetricsError::TooShort {
            what: "trace",
            len: n,
            needed: range.end.max(1),
        });
    }
    let len = range.len() as f64;
    let ss: f64 = range
        .map(|k| {
            (trace.x[oscillator][k] - reference.x[oscillator][k]).powi(2)
                + (trace.y[oscillator][k] - reference.y[oscillator][k]).powi(2)
        })
        .sum();
    Ok((ss / len).sqrt())
}

/// Normalised RMSE of `signal` against `reference` after the best time shift within ±max_shift_s:
/// min over shifts of `RMS(signal[n] − reference[n − shift])` / std(reference). Returns
/// (NRMSE, best shift in s; positive when the signal lags the reference).
pub fn nrmse_best_alignment(
    signal: &[f64],
    reference: &[f64],
    dt_s: f64,
    max_shift_s: f64,
) -> Result<(f64, f64), MetricsError> {
    positive("dt_s", dt_s)?;
    if !(max_shift_s.is_finite() && max_shift_s >= 0.0) {
        return Err(MetricsError::InvalidArgument {
            what: "max_shift_s",
            value: max_shift_s,
        });
    }
    if signal.len() != reference.len() {
        return Err(MetricsError::LengthMismatch {
            what: "signal, reference",
            a: signal.len(),
            b: reference.len(),
        });
    }
    let kmax = (max_shift_s / dt_s).round() as usize;
    check("signal", signal, 2 * kmax + 16)?;
    check("reference", reference, 2 * kmax + 16)?;
    let n = signal.len();
    let range = kmax..n - kmax;
    let rm = mean(&reference[range.clone()]);
    let var = reference[range.clone()]
        .iter()
        .map(|v| (v - rm).powi(2))
        .sum::<f64>()
        / range.len() as f64;
    if var <= 0.0 {
        return Err(MetricsError::NoOscillation { what: "reference" });
    }
    let mut best = (f64::INFINITY, 0.0);
    for s in -(kmax as i64)..=(kmax as i64) {
        let mut ss = 0.0;
        for k in range.clone() {
            let j = (k as i64 - s) as usize;
            ss += (signal[k] - reference[j]).powi(2);
        }
        let e = (ss / range.len() as f64 / var).sqrt();
        if e < best.0 {
            best = (e, s as f64 * dt_s);
        }
    }
    Ok(best)
}

/// Fraction of the (mean-removed, Hann-windowed) signal power above `factor`·f0_hz.
pub fn high_frequency_power_fraction(
    signal: &[f64],
    dt_s: f64,
    f0_hz: f64,
    factor: f64,
) -> Result<f64, MetricsError> {
    check("signal", signal, 16)?;
    positive("dt_s", dt_s)?;
    positive("f0_hz", f0_hz)?;
    positive("factor", factor)?;
    let n = signal.len();
    let m = mean(signal);
    let w = hann(n);
    let mut buf: Vec<Complex<f64>> = signal
        .iter()
        .zip(&w)
        .map(|(v, w)| Complex::new((v - m) * w, 0.0))
        .collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    let df = 1.0 / (n as f64 * dt_s);
    let (mut hi, mut all) = (0.0, 0.0);
    for (k, c) in buf.iter().enumerate().take(n / 2 + 1).skip(1) {
        let p = c.norm_sqr();
        all += p;
        if k as f64 * df > factor * f0_hz {
            hi += p;
        }
    }
    if all <= 0.0 {
        return Err(MetricsError::NoOscillation { what: "signal" });
    }
    Ok(hi / all)
}

/// Quality of a signal against a reference (e.g. spiking vs maths model).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quality {
    /// Normalised RMSE after the best time alignment (1 = as large as the reference's spread).
    pub nrmse: f64,
    /// The best alignment shift (s), positive when the signal lags.
    pub best_shift_s: f64,
    /// Fraction of the signal's power above 5× the reference's oscillation frequency.
    pub high_freq_power_fraction: f64,
}

/// [`Quality`] of `signal` against `reference`: alignment searched within ± half a period.
pub fn signal_quality(
    signal: &[f64],
    reference: &[f64],
    dt_s: f64,
) -> Result<Quality, MetricsError> {
    let f0 = dominant_frequency_hz(reference, dt_s)?;
    let (nrmse, best_shift_s) = nrmse_best_alignment(signal, reference, dt_s, 0.5 / f0)?;
    let high_freq_power_fraction = high_frequency_power_fraction(signal, dt_s, f0, 5.0)?;
    Ok(Quality {
        nrmse,
        best_shift_s,
        high_freq_power_fraction,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(f: f64, a: f64, m: f64, ph: f64, dt: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|k| m + a * (TAU * f * (k as f64 * dt) + ph).cos())
            .collect()
    }

    #[test]
    fn wrap_is_in_half_open_interval() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(0.5) - 0.5).abs() < 1e-15);
        assert!((wrap_pi(-7.0) - (-7.0 + TAU)).abs() < 1e-12);
    }

    #[test]
    fn frequency_of_synthetic_sines_within_one_part_per_million() {
        let dt = 0.001;
        for &f in &[0.3, 0.5, 0.7227, 0.9, 1.234, 2.0, 5.5] {
            for &ph in &[0.0, 1.0, 2.5] {
                let s = sine(f, 0.25, 0.03, ph, dt, 10_000);
                let est = dominant_frequency_hz(&s, dt).unwrap();
                assert!(((est - f) / f).abs() < 1e-6, "f {f} ph {ph}: {est}");
            }
        }
    }

    #[test]
    fn frequency_is_robust_to_noise_and_harmonics() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let dt = 0.001;
        let f = 0.72;
        let s: Vec<f64> = (0..10_000)
            .map(|k| {
                let t = k as f64 * dt;
                (TAU * f * t).sin()
                    + 0.2 * (3.0 * TAU * f * t).sin()
                    + 0.3 * (rng.random::<f64>() - 0.5)
            })
            .collect();
        let est = dominant_frequency_hz(&s, dt).unwrap();
        assert!(((est - f) / f).abs() < 5e-3, "{est}");
    }

    #[test]
    fn constant_signal_has_no_frequency() {
        assert!(matches!(
            dominant_frequency_hz(&[1.0; 100], 0.01),
            Err(MetricsError::NoOscillation { .. })
        ));
        let mut s = vec![0.0; 100];
        s[3] = f64::NAN;
        assert!(matches!(
            dominant_frequency_hz(&s, 0.01),
            Err(MetricsError::NonFinite { index: 3, .. })
        ));
    }

    #[test]
    fn sine_fit_recovers_amplitude_mean_phase_on_fractional_windows() {
        let dt = 0.001;
        // 4.33 periods: a plain mean would be biased by ~0.013, the fit is not.
        let s = sine(0.7227, 0.228, 0.0, 0.9, dt, 6000);
        let fit = fit_sine(&s, dt, 0.0, 0.7227).unwrap();
        assert!((fit.amplitude - 0.228).abs() < 1e-9);
        assert!(fit.mean.abs() < 1e-9);
        assert!((fit.phase_rad - 0.9).abs() < 1e-9);
        assert!(fit.residual_rms < 1e-9);
        assert!(mean(&s).abs() > 1e-3);
    }

    #[test]
    fn lag_sign_positive_when_signal_lags() {
        let dt = 0.001;
        let a = fit_sine(&sine(1.0, 1.0, 0.0, 0.0, dt, 5000), dt, 0.0, 1.0).unwrap();
        let b = fit_sine(&sine(1.0, 1.0, 0.0, -PI / 4.0, dt, 5000), dt, 0.0, 1.0).unwrap();
        assert!((phase_lag_rad(&a, &b) - PI / 4.0).abs() < 1e-9);
    }

    #[test]
    fn settle_time_finds_last_violation() {
        let t: Vec<f64> = (1..=10).map(|k| k as f64).collect();
        let e = [5.0, 4.0, 0.1, 3.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1];
        assert_eq!(time_to_settle(&t, &e, 0.5, 0.0), Some(5.0));
        assert_eq!(time_to_settle(&t, &e, 0.5, 4.5), Some(0.5));
        let bad = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 1.0];
        assert_eq!(time_to_settle(&t, &bad, 0.5, 0.0), None);
    }

    #[test]
    fn nrmse_finds_the_shift_and_is_zero_for_a_shifted_copy() {
        let dt = 0.001;
        let n = 8000;
        let r = sine(0.8, 1.0, 0.0, 0.0, dt, n);
        let s = sine(0.8, 1.0, 0.0, -TAU * 0.8 * 0.05, dt, n); // lags by 50 ms
        let (e, shift) = nrmse_best_alignment(&s, &r, dt, 0.3).unwrap();
        assert!(e < 1e-9, "{e}");
        assert!((shift - 0.05).abs() < 1e-12, "{shift}");
        // Half the amplitude: NRMSE = rms(0.5 sin)/rms(sin) = 0.5.
        let h: Vec<f64> = r.iter().map(|v| 0.5 * v).collect();
        let (e2, _) = nrmse_best_alignment(&h, &r, dt, 0.3).unwrap();
        assert!((e2 - 0.5).abs() < 2e-3, "{e2}");
    }

    #[test]
    fn quality_of_a_noisy_delayed_copy() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let dt = 0.001;
        let n = 10_000;
        let r = sine(0.72, 0.2, 0.0, 0.0, dt, n);
        // Delayed by 30 ms plus uniform noise of rms 0.02 (10 % of the reference's rms 0.1414).
        let noise_rms = 0.02;
        let half_width = noise_rms * 3f64.sqrt();
        let s: Vec<f64> = sine(0.72, 0.2, 0.0, -TAU * 0.72 * 0.03, dt, n)
            .into_iter()
            .map(|v| v + half_width * (2.0 * rng.random::<f64>() - 1.0))
            .collect();
        let q = signal_quality(&s, &r, dt).unwrap();
        let expect = noise_rms / (0.2 / 2f64.sqrt());
        assert!((q.nrmse - expect).abs() < 0.01, "{} vs {expect}", q.nrmse);
        assert!((q.best_shift_s - 0.03).abs() < 0.002, "{}", q.best_shift_s);
        // White noise spreads evenly over 0..500 Hz, so almost all its power is above 3.6 Hz:
        // fraction ≈ noise power / total power = 0.0004 / (0.02 + 0.0004).
        let frac_expect = 0.0004 / 0.0204;
        assert!(
            (q.high_freq_power_fraction - frac_expect).abs() < 0.2 * frac_expect,
            "{} vs {frac_expect}",
            q.high_freq_power_fraction
        );
    }

    #[test]
    fn high_frequency_fraction_matches_power_ratio() {
        let dt = 0.001;
        let f = 0.7;
        let s: Vec<f64> = (0..10_000)
            .map(|k| {
                let t = k as f64 * dt;
                (TAU * f * t).sin() + 0.1 * (TAU * 10.0 * f * t).sin()
            })
            .collect();
        let frac = high_frequency_power_fraction(&s, dt, f, 5.0).unwrap();
        let expect = 0.01 / 1.01;
        assert!((frac - expect).abs() < 2e-4, "{frac} vs {expect}");
        let clean = sine(f, 1.0, 0.3, 0.2, dt, 10_000);
        assert!(high_frequency_power_fraction(&clean, dt, f, 5.0).unwrap() < 1e-6);
    }
}
