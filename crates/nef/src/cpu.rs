//! The CPU's instruction-set extensions that the kernels use, detected once per process and
//! stored with each built model ([`crate::Model::cpu`]), so the step dispatches on a plain
//! field instead of asking the CPU again.

use std::sync::OnceLock;

/// Which hand-written or feature-compiled kernels may run on this CPU. The fields are private:
/// a value that enables a feature comes only from [`CpuFeatures::detect`], so a kernel selected
/// by it never runs an instruction the CPU lacks (the `unsafe` calls of the dispatch rely on
/// this). [`CpuFeatures::portable`] and [`CpuFeatures::without_avx512`] only take features away.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CpuFeatures {
    /// AVX2, FMA and POPCNT (the hand-written AVX2 LIF kernel, AVX2 decode sums).
    avx2_fma: bool,
    /// AVX-512 F/VL/DQ/BW with FMA and POPCNT (the AVX-512 build of the LIF kernel).
    avx512: bool,
}

static DETECTED: OnceLock<CpuFeatures> = OnceLock::new();

impl CpuFeatures {
    /// This CPU's features (detected on the first call, then read back).
    pub fn detect() -> CpuFeatures {
        *DETECTED.get_or_init(|| {
            #[cfg(target_arch = "x86_64")]
            {
                use std::arch::is_x86_feature_detected as has;
                let avx2_fma = has!("avx2") && has!("fma") && has!("popcnt");
                let avx512 = avx2_fma
                    && has!("avx512f")
                    && has!("avx512vl")
                    && has!("avx512dq")
                    && has!("avx512bw");
                CpuFeatures { avx2_fma, avx512 }
            }
            #[cfg(not(target_arch = "x86_64"))]
            CpuFeatures::portable()
        })
    }
    /// No extensions: the portable kernels only (the same bits as every other variant).
    pub const fn portable() -> CpuFeatures {
        CpuFeatures {
            avx2_fma: false,
            avx512: false,
        }
    }
    /// These features less AVX-512 (to run the AVX2 kernels on an AVX-512 CPU).
    pub const fn without_avx512(self) -> CpuFeatures {
        CpuFeatures {
            avx2_fma: self.avx2_fma,
            avx512: false,
        }
    }
    /// True when AVX2, FMA and POPCNT may be used.
    pub const fn has_avx2_fma(&self) -> bool {
        self.avx2_fma
    }
    /// True when the AVX-512 subsets of the LIF kernel's build (with FMA, POPCNT) may be used.
    pub const fn has_avx512(&self) -> bool {
        self.avx512
    }
    /// The name of the LIF kernel these features select: `avx512`, `avx2` or `portable`.
    pub const fn lif_kernel(&self) -> &'static str {
        if self.avx512 {
            "avx512"
        } else if self.avx2_fma {
            "avx2"
        } else {
            "portable"
        }
    }
}

impl Default for CpuFeatures {
    /// [`CpuFeatures::detect`].
    fn default() -> Self {
        CpuFeatures::detect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detection_is_stable_and_only_narrowed() {
        let d = CpuFeatures::detect();
        assert_eq!(d, CpuFeatures::detect());
        assert!(
            !d.has_avx512() || d.has_avx2_fma(),
            "AVX-512 kernel needs AVX2 + FMA"
        );
        assert_eq!(CpuFeatures::portable().lif_kernel(), "portable");
        assert!(!d.without_avx512().has_avx512());
        assert_eq!(d.without_avx512().has_avx2_fma(), d.has_avx2_fma());
    }
}
