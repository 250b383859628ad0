//! The floating-point precision of a simulation (Nengo's `nengo.rc` section `precision`, key
//! `bits`: 64 or 32) and the small float trait the step's kernels are written over.
//!
//! [`Precision::F64`] (the default) is what `nef` always did. [`Precision::F32`] stores the
//! step's per-neuron arrays (neuron state, scaled encoders, biases, merged decoders, currents)
//! and the synapse states in `f32` and runs the LIF, encode, decode and Lowpass kernels in
//! `f32`; decoder solves stay in `f64` and are rounded once (as Nengo does: its solvers run in
//! float64 and the built signals are cast). The kernels are one generic code path over
//! [`Real`], monomorphised twice, so each precision has its own vectorised build (f64: 4 lanes
//! on AVX2, 8 on AVX-512; f32: 8 and 16).

use crate::error::BuildError;

/// Floating-point precision of the simulator's step (Nengo's `precision.bits`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Precision {
    /// 64-bit floats everywhere (Nengo's default, and `nef`'s).
    #[default]
    F64,
    /// 32-bit floats for the step's arrays and kernels; decoder solves in 64 bits, rounded once.
    F32,
}

impl Precision {
    /// The precision of Nengo's `bits` value: 32 or 64; any other is an
    /// [`BuildError::InvalidParameter`] naming `precision.bits`.
    pub fn from_bits(bits: u32) -> Result<Precision, BuildError> {
        match bits {
            64 => Ok(Precision::F64),
            32 => Ok(Precision::F32),
            b => Err(BuildError::InvalidParameter {
                object: "precision".into(),
                field: "bits".into(),
                value: b.to_string(),
                allowed: "32 or 64".into(),
            }),
        }
    }
    /// Bits of one float: 64 or 32.
    pub fn bits(self) -> u32 {
        match self {
            Precision::F64 => 64,
            Precision::F32 => 32,
        }
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.bits())
    }
}

impl std::str::FromStr for Precision {
    type Err = BuildError;
    /// `"32"` or `"64"` (also `"f32"`, `"f64"`).
    fn from_str(s: &str) -> Result<Precision, BuildError> {
        let t = s.trim();
        let digits = t.strip_prefix('f').unwrap_or(t);
        match digits.parse::<u32>() {
            Ok(b) => Precision::from_bits(b),
            Err(_) => Err(BuildError::InvalidParameter {
                object: "precision".into(),
                field: "bits".into(),
                value: format!("{s:?}"),
                allowed: "32 or 64".into(),
            }),
        }
    }
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// A float the step's kernels run on: `f64` or `f32` (sealed). Every operation is the IEEE
/// operation of that width, so a kernel gives the same bits on every CPU variant.
pub trait Real:
    sealed::Sealed
    + Copy
    + Default
    + PartialOrd
    + PartialEq
    + std::fmt::Debug
    + Send
    + Sync
    + 'static
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
    + std::ops::AddAssign
    + std::ops::SubAssign
    + std::ops::MulAssign
{
    /// The compare mask of one lane: `u64` for `f64`, `u32` for `f32` (all bits set = true), so
    /// a block's masks vectorise with its floats.
    type Mask: Copy + Default + PartialEq + Send + Sync + std::fmt::Debug + 'static;
    /// The precision this type stands for.
    const PRECISION: Precision;
    /// 0.
    const ZERO: Self;
    /// −0.
    const NEG_ZERO: Self;
    /// 1.
    const ONE: Self;
    /// The mask "false" (0).
    const FALSE: Self::Mask;
    /// `x` rounded to this width (exact for `f64`).
    fn from_f64(x: f64) -> Self;
    /// The value as `f64` (exact).
    fn to_f64(self) -> f64;
    /// `self · a + b`, rounded once.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// The standard library's `exp_m1`.
    fn exp_m1(self) -> Self;
    /// The standard library's `ln_1p`.
    fn ln_1p(self) -> Self;
    /// `expm1` on [−1/8, 0] by polynomial ([`crate::fastmath`]).
    fn expm1_small(self) -> Self;
    /// `log1p` on [−1/8, 0] by polynomial ([`crate::fastmath`]).
    fn log1p_small(self) -> Self;
    /// True for +0 exactly (the bit pattern 0).
    fn is_positive_zero(self) -> bool;
    /// The largest value below `self`.
    fn next_down(self) -> Self;
    /// The mask of `b`: all bits set for true.
    fn mask(b: bool) -> Self::Mask;
}

impl Real for f64 {
    type Mask = u64;
    const PRECISION: Precision = Precision::F64;
    const ZERO: f64 = 0.0;
    const NEG_ZERO: f64 = -0.0;
    const ONE: f64 = 1.0;
    const FALSE: u64 = 0;
    #[inline(always)]
    fn from_f64(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn mul_add(self, a: f64, b: f64) -> f64 {
        f64::mul_add(self, a, b)
    }
    #[inline(always)]
    fn exp_m1(self) -> f64 {
        f64::exp_m1(self)
    }
    #[inline(always)]
    fn ln_1p(self) -> f64 {
        f64::ln_1p(self)
    }
    #[inline(always)]
    fn expm1_small(self) -> f64 {
        crate::fastmath::expm1_small(self)
    }
    #[inline(always)]
    fn log1p_small(self) -> f64 {
        crate::fastmath::log1p_small(self)
    }
    #[inline(always)]
    fn is_positive_zero(self) -> bool {
        self.to_bits() == 0
    }
    #[inline(always)]
    fn next_down(self) -> f64 {
        f64::next_down(self)
    }
    #[inline(always)]
    fn mask(b: bool) -> u64 {
        (b as u64).wrapping_neg()
    }
}

impl Real for f32 {
    type Mask = u32;
    const PRECISION: Precision = Precision::F32;
    const ZERO: f32 = 0.0;
    const NEG_ZERO: f32 = -0.0;
    const ONE: f32 = 1.0;
    const FALSE: u32 = 0;
    #[inline(always)]
    fn from_f64(x: f64) -> f32 {
        x as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn mul_add(self, a: f32, b: f32) -> f32 {
        f32::mul_add(self, a, b)
    }
    #[inline(always)]
    fn exp_m1(self) -> f32 {
        f32::exp_m1(self)
    }
    #[inline(always)]
    fn ln_1p(self) -> f32 {
        f32::ln_1p(self)
    }
    #[inline(always)]
    fn expm1_small(self) -> f32 {
        crate::fastmath::expm1_small_f32(self)
    }
    #[inline(always)]
    fn log1p_small(self) -> f32 {
        crate::fastmath::log1p_small_f32(self)
    }
    #[inline(always)]
    fn is_positive_zero(self) -> bool {
        self.to_bits() == 0
    }
    #[inline(always)]
    fn next_down(self) -> f32 {
        f32::next_down(self)
    }
    #[inline(always)]
    fn mask(b: bool) -> u32 {
        (b as u32).wrapping_neg()
    }
}

/// `x` rounded to `f32` and widened back: the value an `f32` state holds.
#[inline(always)]
pub(crate) fn round32(x: f64) -> f64 {
    x as f32 as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_parse_and_reject_with_the_key() {
        assert_eq!(Precision::from_bits(32).unwrap(), Precision::F32);
        assert_eq!(Precision::from_bits(64).unwrap(), Precision::F64);
        assert_eq!("32".parse::<Precision>().unwrap(), Precision::F32);
        assert_eq!("f64".parse::<Precision>().unwrap(), Precision::F64);
        let e = Precision::from_bits(16).unwrap_err().to_string();
        assert!(
            e.contains("bits") && e.contains("16") && e.contains("32 or 64"),
            "{e}"
        );
        let e = "double".parse::<Precision>().unwrap_err().to_string();
        assert!(e.contains("double") && e.contains("32 or 64"), "{e}");
        assert_eq!(Precision::default(), Precision::F64);
        assert_eq!(Precision::F32.to_string(), "32");
    }
}
