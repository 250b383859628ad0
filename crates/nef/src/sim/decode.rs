//! Event-driven decoding: the merged decoder rows of an ensemble's connections and probes, and
//! the sum of the rows of the neurons that spiked.

use crate::neurons::StepOutput;
use crate::precision::Real;

/// The decoders of one ensemble's decoded outputs, merged (see [`merge_decoders`]).
pub(crate) struct MergedDecoders {
    /// Distinct columns, row-major `n × width`.
    pub(crate) weights: Vec<f64>,
    pub(crate) width: usize,
    /// Per output, per component: (column, factor) with output = factor · decoded column.
    pub(crate) maps: Vec<Vec<(usize, f64)>>,
}

/// Most columns compared pairwise when merging (beyond, every column is kept as is).
const MERGE_MAX_COLUMNS: usize = 64;

/// Puts the decoder columns of all of an ensemble's decoded outputs (`(width, n × width
/// row-major weights)` each) side by side, keeping only one of columns that are exact scalar
/// multiples of each other: a column `c` is mapped to an earlier kept column `b` with factor
/// `a` when `a·b_i == c_i` bit for bit for every neuron (duplicates, scaled identities and
/// slices of the same function, e.g. a probe, a recurrent connection ×0.5 and a feed-forward
/// connection of one ensemble). Decoding then costs one pass over the spikes for all outputs
/// and touches each spiking neuron's row once; the outputs are `a × Σ b_i` instead of
/// `Σ a·b_i` (a rounding difference only).
pub(crate) fn merge_decoders(n: usize, parts: &[(usize, &[f64])]) -> MergedDecoders {
    let total: usize = parts.iter().map(|p| p.0).sum();
    let column = |p: usize, k: usize| {
        let (w, weights) = parts[p];
        (0..n).map(move |i| weights[i * w + k])
    };
    let mut kept: Vec<(usize, usize)> = Vec::new(); // (part, column)
    let mut maps: Vec<Vec<(usize, f64)>> = Vec::with_capacity(parts.len());
    for (p, &(w, _)) in parts.iter().enumerate() {
        let mut map = Vec::with_capacity(w);
        for k in 0..w {
            let found = if total <= MERGE_MAX_COLUMNS {
                kept.iter().enumerate().find_map(|(bi, &(bp, bk))| {
                    let first = column(bp, bk).zip(column(p, k)).find(|(b, _)| *b != 0.0)?;
                    let a = first.1 / first.0;
                    column(bp, bk)
                        .zip(column(p, k))
                        .all(|(b, c)| a * b == c)
                        .then_some((bi, a))
                })
            } else {
                None
            };
            map.push(found.unwrap_or_else(|| {
                kept.push((p, k));
                (kept.len() - 1, 1.0)
            }));
        }
        maps.push(map);
    }
    let width = kept.len().div_ceil(4) * 4;
    let mut weights = vec![0.0; n * width];
    for (col, &(p, k)) in kept.iter().enumerate() {
        for (i, x) in column(p, k).enumerate() {
            weights[i * width + col] = x;
        }
    }
    MergedDecoders {
        weights,
        width,
        maps,
    }
}

/// Sums the decoder rows of the spiking neurons, minus those of the negative spikes, times the
/// spike height (or weights · rates), in the precision `T` of the decoders.
#[inline]
pub(crate) fn decode<T: Real>(
    weights: &[T],
    width: usize,
    out: &StepOutput,
    height: f64,
    value: &mut [T],
) {
    value.fill(T::ZERO);
    if !out.rates.is_empty() {
        for (row, &r) in weights.chunks_exact(width).zip(&out.rates) {
            if r != 0.0 {
                let r = T::from_f64(r);
                for (v, &w) in value.iter_mut().zip(row) {
                    *v += w * r;
                }
            }
        }
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: AVX2 is available (checked above)
        unsafe { sum_rows_avx2(weights, width, &out.spiked, value) };
    } else {
        sum_rows_any(weights, width, &out.spiked, value);
    }
    #[cfg(not(target_arch = "x86_64"))]
    sum_rows_any(weights, width, &out.spiked, value);
    // negative spikes (a model with negative rates): minus their rows
    for &i in &out.spiked_negative {
        let row = &weights[i as usize * width..(i as usize + 1) * width];
        for (v, &w) in value.iter_mut().zip(row) {
            *v -= w;
        }
    }
    let height = T::from_f64(height);
    for v in value.iter_mut() {
        *v *= height;
    }
}

/// [`sum_rows_any`] compiled for AVX2 (a row of 4 is one vector add instead of two).
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sum_rows_avx2<T: Real>(weights: &[T], width: usize, spiked: &[u32], value: &mut [T]) {
    sum_rows_any(weights, width, spiked, value);
}

/// Σ of the decoder rows of `spiked` into `value` (zeroed), for any row length `width`.
#[inline(always)]
pub(crate) fn sum_rows_any<T: Real>(weights: &[T], width: usize, spiked: &[u32], value: &mut [T]) {
    match width {
        1 => sum_rows::<_, 1>(weights, spiked, value),
        2 => sum_rows::<_, 2>(weights, spiked, value),
        3 => sum_rows::<_, 3>(weights, spiked, value),
        4 => sum_rows::<_, 4>(weights, spiked, value),
        8 => sum_rows::<_, 8>(weights, spiked, value),
        12 => sum_rows::<_, 12>(weights, spiked, value),
        16 => sum_rows::<_, 16>(weights, spiked, value),
        20 => sum_rows::<_, 20>(weights, spiked, value),
        24 => sum_rows::<_, 24>(weights, spiked, value),
        28 => sum_rows::<_, 28>(weights, spiked, value),
        32 => sum_rows::<_, 32>(weights, spiked, value),
        _ => {
            for &i in spiked {
                let row = &weights[i as usize * width..(i as usize + 1) * width];
                for (v, &w) in value.iter_mut().zip(row) {
                    *v += w;
                }
            }
        }
    }
}

/// Σ of the decoder rows of the spiking neurons, for a fixed width `W` (the hot case).
#[inline(always)]
pub(crate) fn sum_rows<T: Real, const W: usize>(weights: &[T], spiked: &[u32], value: &mut [T]) {
    // two accumulators (even and odd spikes) halve the chain of dependent additions
    let mut acc = [[T::ZERO; W]; 2];
    let rows = weights.as_chunks::<W>().0;
    let pairs = spiked.as_chunks::<2>();
    const AHEAD: usize = 16;
    for (k, &[a, b]) in pairs.0.iter().enumerate() {
        // the rows are scattered over a matrix that is usually out of cache: ask for the rows
        // of the spikes a little ahead so their loads overlap
        #[cfg(target_arch = "x86_64")]
        if let Some(&[pa, pb]) = pairs.0.get(k + AHEAD / 2) {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            // SAFETY: prefetching is a hint; the addresses are inside `rows`
            unsafe {
                _mm_prefetch::<_MM_HINT_T0>(rows[pa as usize].as_ptr().cast());
                _mm_prefetch::<_MM_HINT_T0>(rows[pb as usize].as_ptr().cast());
            }
        }
        let (ra, rb) = (&rows[a as usize], &rows[b as usize]);
        for k in 0..W {
            acc[0][k] += ra[k];
            acc[1][k] += rb[k];
        }
    }
    for &i in pairs.1 {
        let row = &rows[i as usize];
        for k in 0..W {
            acc[0][k] += row[k];
        }
    }
    for k in 0..W {
        value[k] = acc[0][k] + acc[1][k];
    }
}

/// Dense neuron output (spike heights or rates) of a slice of a population.
pub(crate) fn neuron_vector(
    out: &StepOutput,
    height: f64,
    range: std::ops::Range<usize>,
    dst: &mut Vec<f64>,
) {
    dst.clear();
    if !out.rates.is_empty() {
        dst.extend_from_slice(&out.rates[range]);
        return;
    }
    dst.resize(range.len(), 0.0);
    for &i in &out.spiked {
        let i = i as usize;
        if range.contains(&i) {
            dst[i - range.start] += height;
        }
    }
    for &i in &out.spiked_negative {
        let i = i as usize;
        if range.contains(&i) {
            dst[i - range.start] -= height;
        }
    }
}
