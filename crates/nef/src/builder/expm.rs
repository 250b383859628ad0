//! The matrix exponential of the small dense matrices of filter discretisation (zero-order hold
//! of an order-k filter exponentiates a (k + 1) × (k + 1) matrix).
//!
//! The algorithm is the scaling and squaring method of Al-Mohy and Higham (2009, "A new scaling
//! and squaring algorithm for the matrix exponential", SIAM J. Matrix Anal. Appl. 31(3)), with
//! exact 1-norms, in the form Nengo 4.1 uses (its copy of SciPy 0.18's `expm`): the lowest of
//! the Padé degrees 3, 5, 7, 9 whose bound holds, else degree 13 with `s` squarings; for an upper
//! triangular matrix the squarings recompute the diagonal and the first superdiagonal exactly
//! (Code Fragment 2.1 of the paper). The same choices, the same operations in the same order:
//! results agree with Nengo's to a few units in the last place (the products and the LU solve
//! round differently from NumPy's BLAS and LAPACK).

/// A dense square matrix, row-major.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Mat {
    /// Rows (= columns).
    pub(crate) n: usize,
    /// `n × n` entries, row-major.
    pub(crate) v: Vec<f64>,
}

impl Mat {
    pub(crate) fn zeros(n: usize) -> Mat {
        Mat {
            n,
            v: vec![0.0; n * n],
        }
    }

    pub(crate) fn identity(n: usize) -> Mat {
        let mut m = Mat::zeros(n);
        for i in 0..n {
            m.v[i * n + i] = 1.0;
        }
        m
    }

    pub(crate) fn at(&self, i: usize, j: usize) -> f64 {
        self.v[i * self.n + j]
    }

    fn set(&mut self, i: usize, j: usize, x: f64) {
        self.v[i * self.n + j] = x;
    }

    /// `self · other`, each entry summed over j in order.
    fn dot(&self, other: &Mat) -> Mat {
        let n = self.n;
        let mut out = Mat::zeros(n);
        for i in 0..n {
            for k in 0..n {
                let mut acc = self.at(i, 0) * other.at(0, k);
                for j in 1..n {
                    acc += self.at(i, j) * other.at(j, k);
                }
                out.set(i, k, acc);
            }
        }
        out
    }

    /// `s · self`, entry by entry.
    fn scale(&self, s: f64) -> Mat {
        Mat {
            n: self.n,
            v: self.v.iter().map(|x| s * x).collect(),
        }
    }

    /// `self + other`, entry by entry.
    fn add(&self, other: &Mat) -> Mat {
        Mat {
            n: self.n,
            v: self.v.iter().zip(&other.v).map(|(a, b)| a + b).collect(),
        }
    }

    /// The 1-norm: the largest column sum of absolute values.
    fn onenorm(&self) -> f64 {
        (0..self.n)
            .map(|j| {
                let mut s = 0.0;
                for i in 0..self.n {
                    s += self.at(i, j).abs();
                }
                s
            })
            .fold(0.0, f64::max)
    }

    fn is_upper_triangular(&self) -> bool {
        (0..self.n).all(|i| (0..i).all(|j| self.at(i, j) == 0.0))
    }
}

/// `Σ_i c_i · M_i` evaluated left to right (`c_0·M_0 + c_1·M_1 + …`), as NumPy evaluates
/// `b[13]*B6 + b[11]*B4 + b[9]*B2`.
fn lincomb(terms: &[(f64, &Mat)]) -> Mat {
    let mut acc = terms[0].1.scale(terms[0].0);
    for (c, m) in &terms[1..] {
        acc = acc.add(&m.scale(*c));
    }
    acc
}

/// The 1-norm of `A^p` for a non-negative `A`: `max(Aᵀ·…·Aᵀ·1)`.
fn onenorm_power_nonneg(a: &Mat, p: usize) -> f64 {
    let n = a.n;
    let mut v = vec![1.0; n];
    for _ in 0..p {
        // v ← Aᵀ v
        v = (0..n)
            .map(|i| {
                let mut acc = a.at(0, i) * v[0];
                for (j, vj) in v.iter().enumerate().skip(1) {
                    acc += a.at(j, i) * vj;
                }
                acc
            })
            .collect();
    }
    v.into_iter().fold(f64::NEG_INFINITY, f64::max)
}

/// `comb(2p, p) · (2p + 1)!` with p = 2m + 1, for m = 3, 5, 7, 9, 13 (exact integers, rounded
/// once to f64): the reciprocal of |c_{2m+2}| of the paper's bound.
fn abs_c_recip(m: usize) -> f64 {
    match m {
        3 => 4487938430976000.0,
        5 => 1.8236839872145106e28,
        7 => 1.275506339396217e42,
        9 => 7.209685231212166e56,
        13 => 2.4719128253168207e88,
        _ => unreachable!("Padé degree {m}"),
    }
}

/// The extra squarings ℓ(A, m) that keep the truncation bound of degree m below the unit
/// roundoff (the paper's eq. 5.3).
fn ell(a: &Mat, m: usize) -> i64 {
    let p = 2 * m + 1;
    let abs_a = Mat {
        n: a.n,
        v: a.v.iter().map(|x| x.abs()).collect(),
    };
    let abs_norm = onenorm_power_nonneg(&abs_a, p);
    if abs_norm == 0.0 {
        return 0;
    }
    let alpha = abs_norm / (a.onenorm() * abs_c_recip(m));
    let u = 2f64.powi(-53);
    let value = ((alpha / u).log2() / (2 * m) as f64).ceil();
    if value.is_finite() {
        (value as i64).max(0)
    } else {
        0
    }
}

/// The powers of A the Padé approximants use (SciPy forms them lazily; for these tiny matrices
/// all of them cost nothing, and each is the same product either way).
struct Powers {
    a: Mat,
    a2: Mat,
    a4: Mat,
    a6: Mat,
    a8: Mat,
    a10: Mat,
}

impl Powers {
    fn new(a: &Mat) -> Powers {
        let a2 = a.dot(a);
        let a4 = a2.dot(&a2);
        let a6 = a4.dot(&a2);
        let a8 = a6.dot(&a2);
        let a10 = a4.dot(&a6);
        Powers {
            a: a.clone(),
            a2,
            a4,
            a6,
            a8,
            a10,
        }
    }
    fn d4(&self) -> f64 {
        self.a4.onenorm().powf(1.0 / 4.0)
    }
    fn d6(&self) -> f64 {
        self.a6.onenorm().powf(1.0 / 6.0)
    }
    fn d8(&self) -> f64 {
        self.a8.onenorm().powf(1.0 / 8.0)
    }
    fn d10(&self) -> f64 {
        self.a10.onenorm().powf(1.0 / 10.0)
    }

    /// (U, V) of the Padé approximant of degree 3, 5, 7 or 9.
    fn pade(&self, m: usize) -> (Mat, Mat) {
        let id = Mat::identity(self.a.n);
        let (a2, a4, a6, a8) = (&self.a2, &self.a4, &self.a6, &self.a8);
        match m {
            3 => {
                let b = [120., 60., 12., 1.];
                let u = self.a.dot(&lincomb(&[(b[3], a2), (b[1], &id)]));
                let v = lincomb(&[(b[2], a2), (b[0], &id)]);
                (u, v)
            }
            5 => {
                let b = [30240., 15120., 3360., 420., 30., 1.];
                let u = self.a.dot(&lincomb(&[(b[5], a4), (b[3], a2), (b[1], &id)]));
                let v = lincomb(&[(b[4], a4), (b[2], a2), (b[0], &id)]);
                (u, v)
            }
            7 => {
                let b = [
                    17297280., 8648640., 1995840., 277200., 25200., 1512., 56., 1.,
                ];
                let u = self
                    .a
                    .dot(&lincomb(&[(b[7], a6), (b[5], a4), (b[3], a2), (b[1], &id)]));
                let v = lincomb(&[(b[6], a6), (b[4], a4), (b[2], a2), (b[0], &id)]);
                (u, v)
            }
            9 => {
                let b = [
                    17643225600.,
                    8821612800.,
                    2075673600.,
                    302702400.,
                    30270240.,
                    2162160.,
                    110880.,
                    3960.,
                    90.,
                    1.,
                ];
                let u = self.a.dot(&lincomb(&[
                    (b[9], a8),
                    (b[7], a6),
                    (b[5], a4),
                    (b[3], a2),
                    (b[1], &id),
                ]));
                let v = lincomb(&[(b[8], a8), (b[6], a6), (b[4], a4), (b[2], a2), (b[0], &id)]);
                (u, v)
            }
            _ => unreachable!("Padé degree {m}"),
        }
    }

    /// (U, V) of the degree-13 Padé approximant of `2^−s·A`.
    fn pade13_scaled(&self, s: i64) -> (Mat, Mat) {
        let b = [
            64764752532480000.,
            32382376266240000.,
            7771770303897600.,
            1187353796428800.,
            129060195264000.,
            10559470521600.,
            670442572800.,
            33522128640.,
            1323241920.,
            40840800.,
            960960.,
            16380.,
            182.,
            1.,
        ];
        let id = Mat::identity(self.a.n);
        let p2 = |e: i64| 2f64.powi(-(e as i32));
        let bm = self.a.scale(p2(s));
        let b2 = self.a2.scale(p2(2 * s));
        let b4 = self.a4.scale(p2(4 * s));
        let b6 = self.a6.scale(p2(6 * s));
        let u2 = b6.dot(&lincomb(&[(b[13], &b6), (b[11], &b4), (b[9], &b2)]));
        let inner = u2
            .add(&b6.scale(b[7]))
            .add(&b4.scale(b[5]))
            .add(&b2.scale(b[3]))
            .add(&id.scale(b[1]));
        let u = bm.dot(&inner);
        let v2 = b6.dot(&lincomb(&[(b[12], &b6), (b[10], &b4), (b[8], &b2)]));
        let v = v2
            .add(&b6.scale(b[6]))
            .add(&b4.scale(b[4]))
            .add(&b2.scale(b[2]))
            .add(&id.scale(b[0]));
        (u, v)
    }
}

/// Solves `Q X = P` by LU with partial pivoting (LAPACK's `gesv` algorithm, unblocked);
/// `None` for an exactly singular Q.
pub(crate) fn solve(q: &Mat, p: &Mat) -> Option<Mat> {
    let n = q.n;
    let mut lu = q.clone();
    let mut x = p.clone();
    for k in 0..n {
        // the first row of largest |entry| in column k at or below the diagonal
        let mut piv = k;
        for i in k + 1..n {
            if lu.at(i, k).abs() > lu.at(piv, k).abs() {
                piv = i;
            }
        }
        if lu.at(piv, k) == 0.0 {
            return None;
        }
        if piv != k {
            for j in 0..n {
                lu.v.swap(k * n + j, piv * n + j);
                x.v.swap(k * n + j, piv * n + j);
            }
        }
        let inv = 1.0 / lu.at(k, k);
        for i in k + 1..n {
            let l = lu.at(i, k) * inv;
            lu.set(i, k, l);
            for j in k + 1..n {
                let y = lu.at(i, j) - l * lu.at(k, j);
                lu.set(i, j, y);
            }
        }
    }
    // L y = P (unit lower), then U x = y, column by column
    for c in 0..n {
        for i in 1..n {
            let mut s = x.at(i, c);
            for j in 0..i {
                s -= lu.at(i, j) * x.at(j, c);
            }
            x.set(i, c, s);
        }
        for i in (0..n).rev() {
            let mut s = x.at(i, c);
            for j in i + 1..n {
                s -= lu.at(i, j) * x.at(j, c);
            }
            x.set(i, c, s / lu.at(i, i));
        }
    }
    Some(x)
}

/// `(V − U)⁻¹ (U + V)`: the Padé approximant r(A) from its odd and even parts.
fn solve_pq(u: &Mat, v: &Mat) -> Option<Mat> {
    let p = u.add(v);
    let q = u.scale(-1.0).add(v);
    solve(&q, &p)
}

/// `sinh(x)/x`, by its Taylor polynomial near 0.
fn sinch(x: f64) -> f64 {
    let x2 = x * x;
    if x.abs() < 0.0135 {
        1.0 + (x2 / 6.0) * (1.0 + (x2 / 20.0) * (1.0 + (x2 / 42.0)))
    } else {
        x.sinh() / x
    }
}

/// The (1, 2) entry of `exp([[λ1, t12], [0, λ2]])` without cancellation (Higham 2008, eq. 10.42).
fn eq_10_42(lam_1: f64, lam_2: f64, t_12: f64) -> f64 {
    let a = 0.5 * (lam_1 + lam_2);
    let b = 0.5 * (lam_1 - lam_2);
    t_12 * a.exp() * sinch(b)
}

/// Code Fragment 2.1: squares `x = r(2^−s T)` s times, recomputing the diagonal and the first
/// superdiagonal of each `exp(2^−i T)` exactly.
fn fragment_2_1(mut x: Mat, t: &Mat, s: i64) -> Mat {
    let n = x.n;
    let diag: Vec<f64> = (0..n).map(|k| t.at(k, k)).collect();
    let scale = 2f64.powi(-(s as i32));
    for (k, d) in diag.iter().enumerate() {
        x.set(k, k, (scale * d).exp());
    }
    for i in (0..s).rev() {
        x = x.dot(&x);
        let scale = 2f64.powi(-(i as i32));
        for (k, d) in diag.iter().enumerate() {
            x.set(k, k, (scale * d).exp());
        }
        for k in 0..n.saturating_sub(1) {
            let lam_1 = scale * diag[k];
            let lam_2 = scale * diag[k + 1];
            let t_12 = scale * t.at(k, k + 1);
            x.set(k, k + 1, eq_10_42(lam_1, lam_2, t_12));
        }
    }
    x
}

/// `e^A` of a square matrix; `None` where it cannot be formed (a singular Padé denominator,
/// which needs non-finite or astronomically large entries).
pub(crate) fn expm(a: &Mat) -> Option<Mat> {
    let n = a.n;
    if n == 0 {
        return Some(Mat::zeros(0));
    }
    if n == 1 {
        return Some(Mat {
            n: 1,
            v: vec![a.v[0].exp()],
        });
    }
    let upper = a.is_upper_triangular();
    let h = Powers::new(a);
    let eta_1 = h.d4().max(h.d6());
    if eta_1 < 1.495585217958292e-2 && ell(a, 3) == 0 {
        let (u, v) = h.pade(3);
        return solve_pq(&u, &v);
    }
    let eta_2 = h.d4().max(h.d6());
    if eta_2 < 2.53939833006323e-1 && ell(a, 5) == 0 {
        let (u, v) = h.pade(5);
        return solve_pq(&u, &v);
    }
    let eta_3 = h.d6().max(h.d8());
    if eta_3 < 9.504178996162932e-1 && ell(a, 7) == 0 {
        let (u, v) = h.pade(7);
        return solve_pq(&u, &v);
    }
    if eta_3 < 2.097847961257068e0 && ell(a, 9) == 0 {
        let (u, v) = h.pade(9);
        return solve_pq(&u, &v);
    }
    let eta_4 = h.d8().max(h.d10());
    let eta_5 = eta_3.min(eta_4);
    let theta_13 = 4.25;
    let s0 = (eta_5 / theta_13).log2().ceil();
    let s0 = if s0.is_finite() {
        (s0 as i64).max(0)
    } else {
        0
    };
    // a matrix this large overflows e^A anyway; the cap keeps the exponents representable
    if s0 > 1000 {
        return None;
    }
    let s = s0 + ell(&a.scale(2f64.powi(-(s0 as i32))), 13);
    let (u, v) = h.pade13_scaled(s);
    let x = solve_pq(&u, &v)?;
    if upper {
        Some(fragment_2_1(x, a, s))
    } else {
        let mut x = x;
        for _ in 0..s {
            x = x.dot(&x);
        }
        Some(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mat(n: usize, v: &[f64]) -> Mat {
        Mat { n, v: v.to_vec() }
    }

    fn close(a: &Mat, b: &Mat, rel: f64) {
        let scale = b.v.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
        for (i, (x, y)) in a.v.iter().zip(&b.v).enumerate() {
            assert!(
                (x - y).abs() <= rel * scale,
                "entry {i}: {x} vs {y} (|diff| {:e}, scale {scale:e})",
                (x - y).abs()
            );
        }
    }

    #[test]
    fn zero_and_identity_like_cases() {
        close(&expm(&Mat::zeros(3)).unwrap(), &Mat::identity(3), 0.0);
        let d = mat(3, &[1.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0, 0.5]);
        let want = mat(
            3,
            &[
                1f64.exp(),
                0.0,
                0.0,
                0.0,
                (-2f64).exp(),
                0.0,
                0.0,
                0.0,
                0.5f64.exp(),
            ],
        );
        close(&expm(&d).unwrap(), &want, 4e-16);
        assert_eq!(expm(&mat(1, &[0.3])).unwrap().v, vec![0.3f64.exp()]);
    }

    #[test]
    fn nilpotent_is_a_finite_series() {
        // N = [[0, 1, 2], [0, 0, 3], [0, 0, 0]]: e^N = I + N + N²/2
        let nm = mat(3, &[0.0, 1.0, 2.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0]);
        let want = mat(3, &[1.0, 1.0, 3.5, 0.0, 1.0, 3.0, 0.0, 0.0, 1.0]);
        close(&expm(&nm).unwrap(), &want, 2e-16);
    }

    #[test]
    fn rotation_generator_gives_cos_and_sin() {
        // e^{[[0, −θ], [θ, 0]]} = [[cos θ, −sin θ], [sin θ, cos θ]], over every Padé branch
        for &th in &[1e-4, 0.01, 0.2, 0.9, 1.9, 4.0, 30.0, 300.0] {
            let r = expm(&mat(2, &[0.0, -th, th, 0.0])).unwrap();
            let (c, s) = (th.cos(), th.sin());
            close(&r, &mat(2, &[c, -s, s, c]), 2e-14 * th.max(1.0));
        }
    }

    #[test]
    fn upper_triangular_two_by_two_is_exact() {
        // e^{[[a, b], [0, 0]]} = [[e^a, b (e^a − 1)/a], [0, 1]]: the ZOH of a first-order filter
        for &(a, b) in &[
            (-1e-3, 1e-3),
            (-0.2, 0.001),
            (-1.0, 1.0),
            (-5.0, 0.001),
            (-50.0, 2.0),
            (-700.0, 1.0),
            (0.7, 0.3),
        ] {
            let r = expm(&mat(2, &[a, b, 0.0, 0.0])).unwrap();
            let want = mat(2, &[a.exp(), b * a.exp_m1() / a, 0.0, 1.0]);
            close(&r, &want, 4e-16 * (1.0 + a.abs()));
        }
        // Nengo's values, to the bit: [[-50, 2], [0, 0]] and [[-5, 0.001], [0, 0]]
        let r = expm(&mat(2, &[-50.0, 2.0, 0.0, 0.0])).unwrap();
        assert_eq!(r.v, [1.9287498479639178e-22, 0.04000000000000001, 0.0, 1.0]);
        let r = expm(&mat(2, &[-5.0, 0.001, 0.0, 0.0])).unwrap();
        assert_eq!(
            r.v,
            [0.006737946999085467, 0.00019865241060018293, 0.0, 1.0]
        );
        // past |a| ≈ 1421 the squaring forms 0·∞, as in Nengo (which returns NaN)
        let r = expm(&mat(2, &[-2000.0, 1.0, 0.0, 0.0])).unwrap();
        assert!(r.v[1].is_nan());
    }

    #[test]
    fn jordan_block_and_diagonalisable_matrix() {
        // e^{[[λ, 1], [0, λ]]} = e^λ [[1, 1], [0, 1]]
        for &l in &[-3.0, -0.05, 0.4, 6.0] {
            let r = expm(&mat(2, &[l, 1.0, 0.0, l])).unwrap();
            let e = f64::exp(l);
            close(&r, &mat(2, &[e, e, 0.0, e]), 1e-15);
        }
        // A = S diag(−1, −4) S⁻¹ with S = [[1, 1], [1, 2]]: A = [[2, −3], [6, −7]]
        let r = expm(&mat(2, &[2.0, -3.0, 6.0, -7.0])).unwrap();
        let (e1, e4) = ((-1f64).exp(), (-4f64).exp());
        let want = mat(
            2,
            &[2.0 * e1 - e4, -e1 + e4, 2.0 * e1 - 2.0 * e4, -e1 + 2.0 * e4],
        );
        close(&r, &want, 1e-14);
    }

    #[test]
    fn solve_pivots() {
        let q = mat(3, &[0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0]);
        let x = mat(3, &[1.0, 2.0, 3.0, -1.0, 0.5, 2.0, 0.0, 1.0, -2.0]);
        let p = q.dot(&x);
        close(&solve(&q, &p).unwrap(), &x, 1e-15);
        assert!(solve(&Mat::zeros(2), &Mat::identity(2)).is_none());
    }
}
