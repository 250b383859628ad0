//! S16.15 fixed point (`accum` of the SpiNNaker C kernels, `rig.type_casts.float_to_fix(True,
//! 32, 15)`): 32-bit signed, 15 fractional bits; products in 64 bits rescaled by 2^−15
//! (`docs/semantics.md` §12).

/// A signed 16.15 fixed-point number (raw value / 2^15).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default, Hash)]
pub struct S1615(pub i32);

impl S1615 {
    /// Fractional bits.
    pub const FRAC_BITS: u32 = 15;
    /// One.
    pub const ONE: S1615 = S1615(1 << 15);
    /// Zero.
    pub const ZERO: S1615 = S1615(0);
    /// Largest value, 65535.99997.
    pub const MAX: S1615 = S1615(i32::MAX);
    /// Smallest value, −65536.
    pub const MIN: S1615 = S1615(i32::MIN);

    /// `float_to_fix`: rounds to nearest and saturates to the representable range.
    pub fn from_f64(x: f64) -> S1615 {
        let r = (x * 32768.0).round();
        S1615(r.clamp(i32::MIN as f64, i32::MAX as f64) as i32)
    }
    /// The value as a float.
    pub fn to_f64(self) -> f64 {
        self.0 as f64 / 32768.0
    }
}

/// Saturating addition.
impl std::ops::Add for S1615 {
    type Output = S1615;
    #[inline(always)]
    fn add(self, o: S1615) -> S1615 {
        S1615(self.0.saturating_add(o.0))
    }
}

/// Saturating subtraction.
impl std::ops::Sub for S1615 {
    type Output = S1615;
    #[inline(always)]
    fn sub(self, o: S1615) -> S1615 {
        S1615(self.0.saturating_sub(o.0))
    }
}

/// Product: 64-bit S32.30, shifted right by 15 (truncating toward −∞ like the ARM's `asr`),
/// saturated to 32 bits.
impl std::ops::Mul for S1615 {
    type Output = S1615;
    #[inline(always)]
    fn mul(self, o: S1615) -> S1615 {
        let p = (self.0 as i64 * o.0 as i64) >> 15;
        S1615(p.clamp(i32::MIN as i64, i32::MAX as i64) as i32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ops::{Add, Mul, Sub};

    #[test]
    fn conversions_round_and_saturate() {
        assert_eq!(S1615::from_f64(1.0), S1615::ONE);
        assert_eq!(S1615::from_f64(0.5).0, 16384);
        assert_eq!(S1615::from_f64(-1.5).0, -49152);
        assert_eq!(S1615::from_f64(1e9), S1615::MAX);
        assert_eq!(S1615::from_f64(-1e9), S1615::MIN);
        // resolution 2^-15
        assert_eq!(S1615::from_f64(1.0 / 32768.0).0, 1);
        assert_eq!(S1615::from_f64(0.4 / 32768.0).0, 0);
        assert!((S1615::from_f64(1.23456).to_f64() - 1.23456).abs() < 1.0 / 32768.0);
    }

    #[test]
    fn arithmetic_matches_integer_formulas() {
        let a = S1615::from_f64(1.5);
        let b = S1615::from_f64(-2.25);
        assert_eq!(a.mul(b).to_f64(), -3.375);
        assert_eq!(a.add(b).to_f64(), -0.75);
        assert_eq!(a.sub(b).to_f64(), 3.75);
        // truncation toward −∞ of the 2^-15 remainder: (1 raw)·(0.5) = 0.5 raw → 0; (−1)·0.5 → −1
        assert_eq!(S1615(1).mul(S1615::from_f64(0.5)).0, 0);
        assert_eq!(S1615(-1).mul(S1615::from_f64(0.5)).0, -1);
        assert_eq!(S1615::MAX.add(S1615::ONE), S1615::MAX);
        assert_eq!(
            S1615::from_f64(300.0).mul(S1615::from_f64(300.0)),
            S1615::MAX
        );
    }
}
