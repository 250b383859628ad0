//! Distributions for ensemble parameters (docs/semantics.md §2): uniform, choice, explicit arrays,
//! and Nengo's quasi-random `ScatteredHypersphere` (R_k sequence + inverse-CDF spherical coordinate
//! transform + random rotation) and i.i.d. `UniformHypersphere`.
//!
//! Difference from Nengo: the random streams are ChaCha8 instead of NumPy's MT19937, and the
//! inverse regularised incomplete beta function is computed to machine precision (Nengo's default
//! `sct-approx` interpolates a shipped table), so the point *sets* are statistically equivalent,
//! not identical.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution as _, StandardNormal};

/// A distribution of scalars (one value per neuron) or of vectors (one row per sample).
#[derive(Debug, Clone, PartialEq)]
pub enum Dist {
    /// Uniform on [low, high).
    Uniform {
        /// Lower bound (inclusive).
        low: f64,
        /// Upper bound (exclusive).
        high: f64,
    },
    /// Uniformly chosen among the given values (scalars: each option one value).
    Choice(Vec<f64>),
    /// Gaussian with the given mean and standard deviation.
    Gaussian {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        std: f64,
    },
    /// Quasi-random points on the unit sphere (`surface = true`) or in the unit ball.
    ScatteredHypersphere {
        /// Surface of the sphere (encoders) or the whole ball (eval points).
        surface: bool,
    },
    /// Independent uniform points on the unit sphere or in the unit ball.
    UniformHypersphere {
        /// Surface of the sphere or the whole ball.
        surface: bool,
    },
    /// Explicit values: `n` scalars, or `n × d` row-major.
    Explicit(Vec<f64>),
}

impl Dist {
    /// Uniform on [low, high).
    pub fn uniform(low: f64, high: f64) -> Self {
        Dist::Uniform { low, high }
    }

    /// Short description for error messages.
    pub fn describe(&self) -> String {
        match self {
            Dist::Uniform { low, high } => format!("Uniform({low}, {high})"),
            Dist::Choice(v) => format!("Choice({} options)", v.len()),
            Dist::Gaussian { mean, std } => format!("Gaussian({mean}, {std})"),
            Dist::ScatteredHypersphere { surface } => {
                format!("ScatteredHypersphere(surface={surface})")
            }
            Dist::UniformHypersphere { surface } => {
                format!("UniformHypersphere(surface={surface})")
            }
            Dist::Explicit(v) => format!("explicit array of {} values", v.len()),
        }
    }

    /// Samples `n` scalars. Hypersphere distributions are sampled in one dimension.
    pub fn sample_scalars(&self, n: usize, rng: &mut ChaCha8Rng) -> Result<Vec<f64>, String> {
        match self {
            Dist::Uniform { low, high } => {
                if !(low.is_finite() && high.is_finite() && low <= high) {
                    return Err(format!(
                        "Uniform bounds must be finite with low <= high, got [{low}, {high})"
                    ));
                }
                Ok((0..n)
                    .map(|_| low + (high - low) * rng.random::<f64>())
                    .collect())
            }
            Dist::Choice(opts) => {
                if opts.is_empty() {
                    return Err("Choice needs at least one option".into());
                }
                Ok((0..n)
                    .map(|_| opts[rng.random_range(0..opts.len())])
                    .collect())
            }
            Dist::Gaussian { mean, std } => {
                if !(std.is_finite() && *std > 0.0 && mean.is_finite()) {
                    return Err(format!(
                        "Gaussian needs finite mean and std > 0, got ({mean}, {std})"
                    ));
                }
                Ok((0..n)
                    .map(|_| {
                        let z: f64 = StandardNormal.sample(rng);
                        mean + std * z
                    })
                    .collect())
            }
            Dist::Explicit(v) => {
                if v.len() != n {
                    return Err(format!("explicit array has {} values, need {n}", v.len()));
                }
                Ok(v.clone())
            }
            Dist::ScatteredHypersphere { .. } | Dist::UniformHypersphere { .. } => {
                self.sample_vectors(n, 1, rng)
            }
        }
    }

    /// Samples `n` vectors of dimension `d`, row-major `n × d`. Scalar distributions fill every
    /// component independently.
    pub fn sample_vectors(
        &self,
        n: usize,
        d: usize,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<f64>, String> {
        match self {
            Dist::ScatteredHypersphere { surface } => {
                Ok(scattered_hypersphere(n, d, *surface, rng))
            }
            Dist::UniformHypersphere { surface } => Ok(uniform_hypersphere(n, d, *surface, rng)),
            Dist::Explicit(v) => {
                if v.len() != n * d {
                    return Err(format!(
                        "explicit array has {} values, need {n} x {d} = {}",
                        v.len(),
                        n * d
                    ));
                }
                Ok(v.clone())
            }
            other => other.sample_scalars(n * d, rng),
        }
    }
}

/// Positive root of x^(k+1) = x + 1 (the generalised golden ratio φ_k of the R_k sequence).
fn phi_k(k: usize) -> f64 {
    let mut x = 2.0_f64;
    for _ in 0..60 {
        let p = (k + 1) as f64;
        let f = x.powf(p) - x - 1.0;
        let df = p * x.powf(p - 1.0) - 1.0;
        let nx = x - f / df;
        if (nx - x).abs() < 1e-15 {
            x = nx;
            break;
        }
        x = nx;
    }
    x
}

/// Fisher–Yates shuffle of the rows of a row-major `n × d` array.
fn shuffle_rows(data: &mut [f64], d: usize, rng: &mut ChaCha8Rng) {
    let n = data.len() / d.max(1);
    for i in (1..n).rev() {
        let j = rng.random_range(0..=i);
        if i != j {
            for k in 0..d {
                data.swap(i * d + k, j * d + k);
            }
        }
    }
}

/// The R_k quasi-random sequence on [0,1)^k with a random offset, rows shuffled
/// (docs/semantics.md §2).
pub fn quasirandom_sequence(n: usize, k: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut out = vec![0.0; n * k];
    if k == 1 {
        let s: f64 = rng.random();
        for (i, o) in out.iter_mut().enumerate() {
            *o = (s + i as f64 / n as f64).rem_euclid(1.0);
        }
    } else {
        let phi = phi_k(k);
        let alpha: Vec<f64> = (1..=k).map(|j| phi.powi(-(j as i32))).collect();
        let s: Vec<f64> = (0..k).map(|_| rng.random()).collect();
        for i in 0..n {
            for j in 0..k {
                out[i * k + j] = (s[j] + (i + 1) as f64 * alpha[j]).rem_euclid(1.0);
            }
        }
    }
    shuffle_rows(&mut out, k, rng);
    out
}

/// Quasi-random points on the unit sphere (`surface`) or uniformly in the unit ball
/// (docs/semantics.md §2).
pub fn scattered_hypersphere(n: usize, d: usize, surface: bool, rng: &mut ChaCha8Rng) -> Vec<f64> {
    if n == 0 || d == 0 {
        return Vec::new();
    }
    if d == 1 {
        if surface {
            return quasirandom_sequence(n, 1, rng)
                .into_iter()
                .map(|z| if z - 0.5 >= 0.0 { 1.0 } else { -1.0 })
                .collect();
        }
        let npos = n / 2;
        let mut pts = quasirandom_sequence(npos, 1, rng);
        pts.extend(
            quasirandom_sequence(n - npos, 1, rng)
                .into_iter()
                .map(|z| -z),
        );
        shuffle_rows(&mut pts, 1, rng);
        return pts;
    }
    let k = if surface { d - 1 } else { d };
    let raw = quasirandom_sequence(n, k, rng);
    let kp = d - 1; // angular columns
    let mut mapped = vec![0.0; n * d];
    for i in 0..n {
        let row = &raw[i * k..(i + 1) * k];
        let radius = if surface {
            1.0
        } else {
            row[k - 1].powf(1.0 / d as f64)
        };
        // inverse-CDF of each spherical angle, then the spherical coordinate transform
        let mut sin_prod = 1.0;
        for j in 0..kp {
            let dims = (kp - j) as f64;
            let theta = spherical_coord_ppf(dims, row[j]);
            let mult = if j == kp - 1 { 2.0 } else { 1.0 };
            let ang = mult * std::f64::consts::PI * theta;
            mapped[i * d + j] = sin_prod * ang.cos() * radius;
            sin_prod *= ang.sin();
        }
        mapped[i * d + d - 1] = sin_prod * radius;
    }
    let q = random_orthogonal(d, rng);
    rotate_rows(&mapped, d, &q)
}

/// Inverse CDF of the spherical-coordinate angle (as a fraction of π) for `dims` remaining dims.
fn spherical_coord_ppf(dims: f64, y: f64) -> f64 {
    let yr = if y < 0.5 { y } else { 1.0 - y };
    let z_sq = betaincinv(dims / 2.0, 0.5, 2.0 * yr);
    let x = z_sq.sqrt().clamp(0.0, 1.0).asin() / std::f64::consts::PI;
    if y < 0.5 {
        x
    } else {
        1.0 - x
    }
}

/// A Haar-random `d × d` orthogonal matrix (row-major): QR of a standard normal matrix with the
/// sign of R's diagonal folded into Q. (Nengo uses the polar factor U·Vᵀ of the SVD; both are
/// Haar-distributed.)
pub fn random_orthogonal(d: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut m: Vec<f64> = (0..d * d).map(|_| StandardNormal.sample(rng)).collect();
    // modified Gram-Schmidt on the columns of m
    for j in 0..d {
        for p in 0..j {
            let mut dot = 0.0;
            for i in 0..d {
                dot += m[i * d + j] * m[i * d + p];
            }
            for i in 0..d {
                m[i * d + j] -= dot * m[i * d + p];
            }
        }
        let norm = (0..d)
            .map(|i| m[i * d + j] * m[i * d + j])
            .sum::<f64>()
            .sqrt();
        for i in 0..d {
            m[i * d + j] /= norm;
        }
    }
    m
}

fn rotate_rows(points: &[f64], d: usize, q: &[f64]) -> Vec<f64> {
    let n = points.len() / d;
    let mut out = vec![0.0; n * d];
    for i in 0..n {
        for c in 0..d {
            let mut s = 0.0;
            for k in 0..d {
                s += points[i * d + k] * q[k * d + c];
            }
            out[i * d + c] = s;
        }
    }
    out
}

/// I.i.d. uniform points on the unit sphere or in the unit ball (normalised Gaussians).
pub fn uniform_hypersphere(n: usize, d: usize, surface: bool, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut out = vec![0.0; n * d];
    for i in 0..n {
        let row = &mut out[i * d..(i + 1) * d];
        loop {
            for v in row.iter_mut() {
                *v = StandardNormal.sample(rng);
            }
            let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            if norm > 1e-12 {
                row.iter_mut().for_each(|v| *v /= norm);
                break;
            }
        }
        if !surface {
            let r = rng.random::<f64>().powf(1.0 / d as f64);
            row.iter_mut().for_each(|v| *v *= r);
        }
    }
    out
}

/// Natural log of the gamma function (Lanczos approximation, g = 7, 9 terms; ~1e-15 relative).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x)
    } else {
        let x = x - 1.0;
        let mut a = C[0];
        let t = x + G + 0.5;
        for (i, c) in C.iter().enumerate().skip(1) {
            a += c / (x + i as f64);
        }
        0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
    }
}

/// Continued fraction of the incomplete beta function (modified Lentz).
fn betacf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..500 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h
}

/// I_x(a, 1/2) for a a positive multiple of 1/2 (the spherical-coordinate case), in closed form:
/// I_x(1/2, 1/2) = (2/π) asin √x, I_x(1, 1/2) = 1 − √(1 − x), and
/// I_x(a + 1, b) = I_x(a, b) − x^a (1 − x)^b / (a B(a, b)), B(a + 1, b) = B(a, b)·a/(a + b).
fn betainc_half(a: f64, x: f64) -> f64 {
    let sq = (1.0 - x).sqrt();
    let (mut a0, mut i, mut beta) = if (a * 2.0).round() as i64 % 2 == 1 {
        (
            0.5,
            2.0 / std::f64::consts::PI * x.sqrt().asin(),
            std::f64::consts::PI,
        )
    } else {
        (1.0, 1.0 - sq, 2.0)
    };
    let mut xa = x.powf(a0);
    while a0 < a - 0.25 {
        i -= xa * sq / (a0 * beta);
        beta *= a0 / (a0 + 0.5);
        a0 += 1.0;
        xa *= x;
    }
    i.clamp(0.0, 1.0)
}

/// Regularised incomplete beta function I_x(a, b) for a, b > 0 and x in [0, 1].
pub fn betainc(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    if b == 0.5 && a <= 40.0 && (a * 2.0).fract() == 0.0 {
        return betainc_half(a, x);
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let front = ln_front.exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * betacf(a, b, x) / a
    } else {
        1.0 - front * betacf(b, a, 1.0 - x) / b
    }
}

/// Inverse of the regularised incomplete beta function in x: I_x(a, b) = y (like scipy's
/// `betaincinv`), by safeguarded Newton iteration on a bisection bracket.
pub fn betaincinv(a: f64, b: f64, y: f64) -> f64 {
    if y <= 0.0 {
        return 0.0;
    }
    if y >= 1.0 {
        return 1.0;
    }
    let ln_beta = ln_gamma(a) + ln_gamma(b) - ln_gamma(a + b);
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    let mut x = 0.5;
    for _ in 0..200 {
        let f = betainc(a, b, x) - y;
        if f == 0.0 {
            break;
        }
        if f < 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        let dens = ((a - 1.0) * x.ln() + (b - 1.0) * (1.0 - x).ln() - ln_beta).exp();
        let mut nx = x - f / dens;
        if !(nx > lo && nx < hi && nx.is_finite()) {
            nx = 0.5 * (lo + hi);
        }
        let converged = (nx - x).abs() <= 4.0 * f64::EPSILON * x.max(1e-300)
            || hi - lo <= 4.0 * f64::EPSILON * hi;
        x = nx;
        if converged {
            break;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn betainc_known_closed_forms() {
        // I_x(1, 1/2) = 1 - sqrt(1 - x); I_x(1/2, 1/2) = (2/pi) asin(sqrt(x)); I_x(a, 1) = x^a
        for &x in &[0.01, 0.2, 0.5, 0.77, 0.99] {
            assert!((betainc(1.0, 0.5, x) - (1.0 - (1.0 - x).sqrt())).abs() < 1e-13);
            let arc = 2.0 / std::f64::consts::PI * x.sqrt().asin();
            assert!((betainc(0.5, 0.5, x) - arc).abs() < 1e-13);
            assert!((betainc(2.5, 1.0, x) - x.powf(2.5)).abs() < 1e-13);
            for &(a, b) in &[(1.5, 0.5), (2.0, 0.5), (0.5, 0.5)] {
                let y = betainc(a, b, x);
                assert!((betaincinv(a, b, y) - x).abs() < 1e-11, "a={a} b={b} x={x}");
            }
        }
    }

    #[test]
    fn closed_form_half_matches_continued_fraction() {
        for k in 1..=12 {
            let a = k as f64 / 2.0;
            for &x in &[0.001, 0.1, 0.37, 0.5, 0.8, 0.999] {
                let ln_front = ln_gamma(a + 0.5) - ln_gamma(a) - ln_gamma(0.5)
                    + a * f64::ln(x)
                    + 0.5 * (1.0 - x).ln();
                let cf = if x < (a + 1.0) / (a + 2.5) {
                    ln_front.exp() * betacf(a, 0.5, x) / a
                } else {
                    1.0 - ln_front.exp() * betacf(0.5, a, 1.0 - x) / 0.5
                };
                assert!((betainc(a, 0.5, x) - cf).abs() < 1e-13, "a={a} x={x}");
            }
        }
    }

    #[test]
    fn ln_gamma_matches_factorials() {
        let mut f = 1.0_f64;
        for n in 1..20 {
            assert!((ln_gamma(n as f64) - f.ln()).abs() < 1e-12 * f.ln().abs().max(1.0));
            f *= n as f64;
        }
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-14);
    }

    #[test]
    fn phi_k_is_root() {
        assert!((phi_k(1) - 1.618_033_988_749_895).abs() < 1e-14);
        let p = phi_k(3);
        assert!((p.powi(4) - p - 1.0).abs() < 1e-13);
    }

    #[test]
    fn scattered_surface_points_are_unit_and_balanced() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for d in 1..=5 {
            let pts = scattered_hypersphere(2000, d, true, &mut rng);
            let mut mean = vec![0.0; d];
            for i in 0..2000 {
                let row = &pts[i * d..(i + 1) * d];
                let norm: f64 = row.iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!((norm - 1.0).abs() < 1e-12);
                for k in 0..d {
                    mean[k] += row[k] / 2000.0;
                }
            }
            // quasi-random: the mean is far closer to 0 than i.i.d. (~1/sqrt(2000 d) = 0.01)
            for m in mean {
                assert!(m.abs() < 0.01, "d={d} mean {m}");
            }
        }
    }

    #[test]
    fn scattered_ball_radius_distribution_is_uniform_in_volume() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for d in 1..=4 {
            let n = 4000;
            let pts = scattered_hypersphere(n, d, false, &mut rng);
            // P(|x| < r) = r^d: check at r = 0.5 and 0.8
            for &r in &[0.5, 0.8] {
                let inside = (0..n)
                    .filter(|&i| {
                        pts[i * d..(i + 1) * d]
                            .iter()
                            .map(|v| v * v)
                            .sum::<f64>()
                            .sqrt()
                            < r
                    })
                    .count() as f64
                    / n as f64;
                assert!(
                    (inside - r.powi(d as i32)).abs() < 0.01,
                    "d={d} r={r} {inside}"
                );
            }
        }
    }
}
