//! Tests of the LIF kernels: every variant against the scalar reference, bit for bit; the
//! packed layout; rate curve and gain/bias.

use super::step::*;
use super::*;
use crate::cpu::CpuFeatures;
use crate::neurons::lif_rate;

/// The verified single-neuron trace of docs/semantics.md §1 (v = 0.22944 after step 1, J = 0 at
/// step 2, J = 10 from step 3): 0.21825, 0.69531, spike (t_spike 0.666 ms), 0, 0.16567, 0.6453,
/// spike.
#[test]
fn lif_trace_matches_reference_note() {
    let lif = Lif::default();
    let dt = 0.001;
    let mut st = lif.init_state(vec![0.22944]);
    let mut out = StepOutput::default();
    let js = [0.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0];
    let expect_v = [0.21825, 0.69531, 0.0, 0.0, 0.16567, 0.6453, 0.0];
    let expect_spike = [false, false, true, false, false, false, true];
    for (k, &j) in js.iter().enumerate() {
        lif.step(dt, &[j], &mut st, &mut out);
        assert!(
            (st.voltage_at(0) - expect_v[k]).abs() < 5e-5,
            "step {k}: v = {}",
            st.voltage_at(0)
        );
        assert_eq!(!out.spiked.is_empty(), expect_spike[k], "step {k}");
        if k == 2 {
            // pre-reset v = 1.1489 -> t_spike = 0.000666 s -> r = tau_ref + t_spike
            assert!(
                (st.refractory_time_at(0) - 0.002666).abs() < 1e-6,
                "{}",
                st.refractory_time_at(0)
            );
        }
    }
    // by hand: step 2 is 0.22944·e^{-0.05} exactly
    let mut st = lif.init_state(vec![0.22944]);
    lif.step(dt, &[0.0], &mut st, &mut out);
    assert!((st.voltage_at(0) - 0.22944 * (-0.05f64).exp()).abs() < 1e-15);
}

#[test]
fn fused_step_is_bit_identical_to_plain_step() {
    // min_voltage −0.3: the separate layout; +0: the packed one
    for (min_voltage, layout) in [(-0.3, StateLayout::Separate), (0.0, StateLayout::PackedLif)] {
        let lif = Lif {
            min_voltage,
            ..Lif::default()
        };
        assert_eq!(lif.init_state(vec![0.5]).layout, layout);
        fused_matches_plain(&lif);
    }
}

fn fused_matches_plain(lif: &Lif) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let n = 1001; // a tail after the last full vector
    for d in 0..=4 {
        let bias: Vec<f64> = (0..n).map(|_| rng.random_range(-2.0..3.0)).collect();
        let enc: Vec<f64> = (0..n * d).map(|_| rng.random_range(-8.0..8.0)).collect();
        let v0: Vec<f64> = (0..n).map(|_| rng.random()).collect();
        let (mut a, mut b) = (lif.init_state(v0.clone()), lif.init_state(v0));
        let (mut oa, mut ob) = (StepOutput::default(), StepOutput::default());
        let mut cur = Vec::new();
        let mut total = 0;
        for step in 0..500 {
            let u: Vec<f64> = (0..d)
                .map(|k| ((step * (k + 1)) as f64 * 0.01).sin())
                .collect();
            lif.step_encoded(
                CpuFeatures::detect(),
                0.001,
                &bias,
                &enc,
                &u,
                None,
                &mut cur,
                &mut a,
                &mut oa,
            );
            let mut j = Vec::new();
            encode(&bias, &enc, &u, None, &mut j);
            lif.step(0.001, &j, &mut b, &mut ob);
            assert_eq!(oa.spiked, ob.spiked, "d = {d}, step {step}");
            total += oa.spiked.len();
        }
        assert!(total > 1000, "d = {d}: {total} spikes");
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.voltage), bits(&b.voltage), "d = {d}");
        assert_eq!(
            bits(&a.refractory_time),
            bits(&b.refractory_time),
            "d = {d}"
        );
    }
}

/// The branch-free kernel (in each compiled variant this CPU can run) against `step_one`
/// neuron by neuron, bit for bit: partially refractory neurons, spikes, min_voltage clamps,
/// and voltages starting above threshold (the polynomial's out-of-range fallback).
#[test]
fn every_kernel_variant_matches_the_scalar_reference_bit_for_bit() {
    use rand::{Rng, SeedableRng};
    let lif = Lif {
        min_voltage: -0.3,
        ..Lif::default()
    };
    let dt = 0.001;
    let c = lif.consts(dt);
    assert!(c.small);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let n = 777; // not a multiple of the block or vector width
    let v0: Vec<f64> = (0..n)
        .map(|i| {
            if i % 97 == 0 {
                1.7
            } else {
                rng.random_range(-0.3..1.0)
            }
        })
        .collect();
    let mut r0: Vec<f64> = (0..n).map(|_| rng.random_range(-0.001..0.003)).collect();
    // refractory times whose first `r − dt` lands on or just beside the edges of the whole
    // (rn = 0) and frozen (rn = dt) tests, and a voltage exactly at min_voltage
    let edges = [dt, 2.0 * dt];
    for (k, &e) in edges.iter().enumerate() {
        for (m, r) in [e.next_down(), e, e.next_up()].into_iter().enumerate() {
            r0[5 + 11 * (3 * k + m)] = r;
        }
    }
    let mut v0 = v0;
    v0[3] = lif.min_voltage;
    let currents: Vec<Vec<f64>> = (0..300)
        .map(|_| (0..n).map(|_| rng.random_range(-3.0..40.0)).collect())
        .collect();
    // reference: step_one on every neuron
    let mut reference = NeuronState {
        voltage: v0.clone(),
        refractory_time: r0.clone(),
        layout: StateLayout::Separate,
    };
    let ref_spikes = reference_steps(&c, &mut reference, &currents);
    for (name, f) in kernel_variants() {
        let mut st = NeuronState {
            voltage: v0.clone(),
            refractory_time: r0.clone(),
            layout: StateLayout::Separate,
        };
        let mut out = StepOutput::default();
        for (k, j) in currents.iter().enumerate() {
            f(&lif, dt, j, &mut st, &mut out);
            assert_eq!(out.spiked, ref_spikes[k], "{name}: spikes at step {k}");
        }
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(&st.voltage),
            bits(&reference.voltage),
            "{name}: voltage"
        );
        assert_eq!(
            bits(&st.refractory_time),
            bits(&reference.refractory_time),
            "{name}: refractory time"
        );
    }
    assert!(ref_spikes.iter().map(Vec::len).sum::<usize>() > 10_000);
}

/// `step_one` on every neuron of the separate-layout `st`, for each step's currents; the
/// spikes of each step.
fn reference_steps(c: &LifStep, st: &mut NeuronState, currents: &[Vec<f64>]) -> Vec<Vec<u32>> {
    currents
        .iter()
        .map(|j| {
            let cells = st.voltage.iter_mut().zip(st.refractory_time.iter_mut());
            (0u32..)
                .zip(cells.zip(j))
                .filter_map(|(i, ((v, r), &ji))| c.step_one(ji, v, r).then_some(i))
                .collect()
        })
        .collect()
}

type Variant = fn(&Lif, f64, &[f64], &mut NeuronState, &mut StepOutput);

/// Every compiled variant of the LIF step this CPU can run.
fn kernel_variants() -> Vec<(&'static str, Variant)> {
    let mut variants: Vec<(&str, Variant)> = vec![("portable", |l, dt, j, st, o| {
        l.step_impl::<PortableCompact>(dt, j, st, o)
    })];
    #[cfg(target_arch = "x86_64")]
    {
        if CpuFeatures::detect().has_avx2_fma() {
            // SAFETY: guarded by the feature check
            variants.push(("avx2", |l, dt, j, st, o| unsafe {
                l.step_avx2(dt, j, st, o)
            }));
            // the auto-vectorised block with the x86 compaction (what the AVX-512 build runs)
            variants.push(("x86 compaction", |l, dt, j, st, o| {
                l.step_impl::<X86Compact>(dt, j, st, o)
            }));
        }
        if CpuFeatures::detect().has_avx512() {
            // SAFETY: guarded by the feature check
            variants.push(("avx512", |l, dt, j, st, o| unsafe {
                l.step_avx512(dt, j, st, o)
            }));
        }
    }
    variants
}

/// The packed layout against `step_one` on the separate one, in every kernel variant, bit for
/// bit: the same spikes every step, the same voltages, and Nengo's refractory time wherever it
/// is at least dt (0 elsewhere). Refractory times on and beside the whole / frozen edges, a
/// τ_ref below dt (a spike leaving r < dt), and dt/τ_rc beyond the polynomials (`step_one`).
#[test]
fn packed_layout_matches_the_separate_one_bit_for_bit() {
    use rand::{Rng, SeedableRng};
    let dt = 0.001;
    let cases = [
        (Lif::default(), true),
        (
            Lif {
                tau_ref: 0.0004,
                ..Lif::default()
            },
            true,
        ),
        (
            Lif {
                tau_rc: 0.005,
                ..Lif::default()
            },
            false,
        ),
    ];
    for (case, (lif, small)) in cases.into_iter().enumerate() {
        let c = lif.consts(dt);
        assert_eq!(c.small, small);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5 + case as u64);
        let n = 777;
        let mut r0: Vec<f64> = (0..n).map(|_| rng.random_range(-0.001..0.004)).collect();
        for (k, e) in [dt, 2.0 * dt].into_iter().enumerate() {
            for (m, r) in [e.next_down(), e, e.next_up()].into_iter().enumerate() {
                r0[5 + 11 * (3 * k + m)] = r;
            }
        }
        // a neuron held back (r >= dt) has voltage 0, as after a spike
        let v0: Vec<f64> = (0..n)
            .map(|i| match i {
                _ if r0[i] >= dt => 0.0,
                _ if i % 97 == 0 => 1.7,
                _ if i % 89 == 0 => -0.0,
                _ => rng.random_range(0.0..1.0),
            })
            .collect();
        let currents: Vec<Vec<f64>> = (0..300)
            .map(|_| (0..n).map(|_| rng.random_range(-3.0..40.0)).collect())
            .collect();
        let mut reference = NeuronState {
            voltage: v0.clone(),
            refractory_time: r0.clone(),
            layout: StateLayout::Separate,
        };
        let packed0 = NeuronState {
            voltage: (0..n)
                .map(|i| if r0[i] >= dt { -r0[i] } else { v0[i] })
                .collect(),
            refractory_time: Vec::new(),
            layout: StateLayout::PackedLif,
        };
        let ref_spikes = reference_steps(&c, &mut reference, &currents);
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let expect_r: Vec<f64> = reference
            .refractory_time
            .iter()
            .map(|&r| if r >= dt { r } else { 0.0 })
            .collect();
        assert!(expect_r.iter().any(|&r| r > 0.0));
        for (name, f) in kernel_variants() {
            let mut st = packed0.clone();
            let mut out = StepOutput::default();
            for (k, j) in currents.iter().enumerate() {
                f(&lif, dt, j, &mut st, &mut out);
                assert_eq!(out.spiked, ref_spikes[k], "{name}, case {case}: step {k}");
            }
            assert_eq!(st.layout, StateLayout::PackedLif);
            let v: Vec<f64> = (0..n).map(|i| st.voltage_at(i)).collect();
            let r: Vec<f64> = (0..n).map(|i| st.refractory_time_at(i)).collect();
            assert_eq!(bits(&v), bits(&reference.voltage), "{name}, case {case}");
            assert_eq!(bits(&r), bits(&expect_r), "{name}, case {case}");
            // and unpacked, the separate layout carries on from it with the same bits
            let mut sep = st.clone();
            sep.unpack();
            assert_eq!(sep.layout, StateLayout::Separate);
            assert_eq!(bits(&sep.voltage), bits(&v));
            assert_eq!(bits(&sep.refractory_time), bits(&r));
        }
        assert!(ref_spikes.iter().map(Vec::len).sum::<usize>() > 10_000);
    }
}

/// A packed state given to a LIF whose `min_voltage` is not +0 is unpacked first; an initial
/// voltage below 0 keeps the separate layout.
#[test]
fn packed_layout_only_where_it_is_exact() {
    let lif = Lif::default();
    assert_eq!(
        lif.init_state(vec![0.2, 0.0]).layout,
        StateLayout::PackedLif
    );
    assert_eq!(
        lif.init_state(vec![0.2, -0.1]).layout,
        StateLayout::Separate
    );
    let mut st = lif.init_state(vec![0.2, 0.9]);
    let mut out = StepOutput::default();
    for _ in 0..3 {
        lif.step(0.001, &[0.0, 60.0], &mut st, &mut out);
    }
    let held = st.refractory_time_at(1);
    assert!(
        held >= 0.001,
        "neuron 1 spiked and is refractory: r = {held}"
    );
    let other = Lif {
        min_voltage: -0.5,
        ..Lif::default()
    };
    other.step(0.001, &[-40.0, 60.0], &mut st, &mut out);
    assert_eq!(st.layout, StateLayout::Separate);
    assert_eq!(st.refractory_time.len(), 2);
    assert_eq!(st.refractory_time[1], held - 0.001);
    assert!(
        st.voltage[0] < 0.0,
        "clamped at −0.5, not 0: {}",
        st.voltage[0]
    );
}

/// The kernels' whole / frozen tests on `rn` (`rn <= whole_rn_max`, `rn >= dt`) are
/// `step_one`'s `clamp(dt − rn, 0, dt) == dt` / `== 0` for every double, edges included.
#[test]
fn whole_and_frozen_tests_on_rn_match_the_clamped_step() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for dt in [0.001, 0.0005, 1.0 / 1024.0, 0.01, 1e-4, 0.1, 3.0e-3] {
        let h = whole_rn_max(dt);
        // the closed form against a bisection over the bit patterns of [0, dt]
        let (mut lo, mut hi) = (0u64, dt.to_bits());
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if dt - f64::from_bits(mid) >= dt {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        assert_eq!(h.to_bits(), lo, "dt = {dt}");
        let mut xs = vec![
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            dt,
            -dt,
            2.0 * dt,
        ];
        for x in [h, dt] {
            let (mut up, mut down) = (x, x);
            for _ in 0..4 {
                up = up.next_up();
                down = down.next_down();
                xs.extend([up, down]);
            }
        }
        xs.extend((0..20_000).map(|_| rng.random_range(-2.0 * dt..3.0 * dt)));
        for rn in xs {
            let delta = (dt - rn).clamp(0.0, dt);
            assert_eq!(rn <= h, delta == dt, "whole, dt {dt}, rn {rn:e}");
            assert_eq!(rn >= dt, delta == 0.0, "frozen, dt {dt}, rn {rn:e}");
        }
    }
}

/// With dt/τ_rc beyond the polynomials' range every neuron takes `step_one` (the C library's
/// expm1/log1p), and the spike rate still follows the rate curve.
#[test]
fn large_dt_over_tau_uses_the_general_path() {
    let lif = Lif {
        tau_rc: 0.005,
        ..Lif::default()
    };
    assert!(!lif.consts(0.001).small);
    let js = [1.5, 3.0, 10.0];
    let mut st = lif.init_state(vec![0.0; 3]);
    let mut out = StepOutput::default();
    let mut counts = [0usize; 3];
    for _ in 0..20_000 {
        lif.step(0.001, &js, &mut st, &mut out);
        for &i in &out.spiked {
            counts[i as usize] += 1;
        }
    }
    for (k, &j) in js.iter().enumerate() {
        let measured = counts[k] as f64 / 20.0;
        assert!((measured - lif.rate(j)).abs() < 0.1 + 0.002 * lif.rate(j));
    }
}

#[test]
fn gain_bias_round_trip_and_threshold() {
    let lif = Lif::default();
    for &(m, c) in &[(200.0, -0.5), (400.0, 0.89), (100.0, 0.0), (300.0, -0.99)] {
        let (g, b) = lif.gain_bias(m, c);
        // J(c) = 1 (threshold), rate at x = 1 is m
        assert!((g * c + b - 1.0).abs() < 1e-12);
        assert!((lif.rate(g + b) - m).abs() < 1e-9 * m);
        let (m2, c2) = lif.max_rate_intercept(g, b);
        assert!((m2 - m).abs() < 1e-9 * m && (c2 - c).abs() < 1e-12);
    }
}

#[test]
fn lif_rate_hand_values() {
    // J = 2: 1/(0.002 + 0.02 ln 2) = 63.04 Hz; J = 10: 243.47 Hz (docs/semantics.md §8 table)
    assert!((lif_rate(2.0, 0.02, 0.002) - 63.04).abs() < 0.01);
    assert!((lif_rate(10.0, 0.02, 0.002) - 243.47).abs() < 0.01);
    assert_eq!(lif_rate(1.0, 0.02, 0.002), 0.0);
}

#[test]
fn spiking_lif_mean_rate_matches_rate_curve() {
    let lif = Lif::default();
    let dt = 0.001;
    let js = [1.5, 3.0, 10.0, 20.0];
    let mut st = lif.init_state(vec![0.0; 4]);
    let mut out = StepOutput::default();
    let mut counts = [0usize; 4];
    let steps = 20_000;
    for _ in 0..steps {
        lif.step(dt, &js, &mut st, &mut out);
        for &i in &out.spiked {
            counts[i as usize] += 1;
        }
    }
    for (k, &j) in js.iter().enumerate() {
        let measured = counts[k] as f64 / (steps as f64 * dt);
        assert!(
            (measured - lif.rate(j)).abs() < 0.1 + 0.002 * lif.rate(j),
            "J={j}: {measured} vs {}",
            lif.rate(j)
        );
    }
}

type Variant32 = fn(&Lif, f64, &[f32], &mut NeuronState<f32>, &mut StepOutput);

/// Every compiled `f32` variant of the LIF step this CPU can run.
fn kernel_variants_f32() -> Vec<(&'static str, Variant32)> {
    let mut variants: Vec<(&str, Variant32)> = vec![("portable f32", |l, dt, j, st, o| {
        l.step_impl_t::<f32, PortableCompact>(dt, j, st, o)
    })];
    #[cfg(target_arch = "x86_64")]
    {
        if CpuFeatures::detect().has_avx2_fma() {
            // SAFETY: guarded by the feature check
            variants.push(("avx2 f32", |l, dt, j, st, o| unsafe {
                l.step_t_avx2(dt, j, st, o)
            }));
        }
        if CpuFeatures::detect().has_avx512() {
            // SAFETY: guarded by the feature check
            variants.push(("avx512 f32", |l, dt, j, st, o| unsafe {
                l.step_avx512::<f32>(dt, j, st, o)
            }));
        }
    }
    variants.push(("dispatch f32", |l, dt, j, st, o| {
        l.step_on_f32(CpuFeatures::detect(), dt, j, st, o)
    }));
    variants
}

/// The `f32` kernels (portable, AVX2 8-lane, AVX-512 16-lane build) against the scalar
/// `step_one::<f32>` neuron by neuron, bit for bit, in both layouts: partial steps, spikes,
/// clamps, refractory edges and voltages above threshold.
#[test]
fn every_f32_kernel_variant_matches_the_f32_scalar_reference_bit_for_bit() {
    use rand::{Rng, SeedableRng};
    let dt = 0.001;
    for (case, min_voltage) in [-0.3f64, 0.0].into_iter().enumerate() {
        let lif = Lif {
            min_voltage,
            ..Lif::default()
        };
        let c = lif.consts_t::<f32>(dt);
        assert!(c.small);
        let dt32 = dt as f32;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11 + case as u64);
        let n = 777;
        let mut r0: Vec<f32> = (0..n).map(|_| rng.random_range(-0.001..0.003)).collect();
        for (k, e) in [dt32, 2.0 * dt32].into_iter().enumerate() {
            for (m, r) in [e.next_down(), e, e.next_up()].into_iter().enumerate() {
                r0[5 + 11 * (3 * k + m)] = r;
            }
        }
        let packed = min_voltage == 0.0;
        let v0: Vec<f32> = (0..n)
            .map(|i| match i {
                _ if packed && r0[i] >= dt32 => 0.0,
                _ if i % 97 == 0 => 1.7,
                _ if packed => rng.random_range(0.0..1.0),
                _ => rng.random_range(-0.3..1.0),
            })
            .collect();
        let currents: Vec<Vec<f32>> = (0..300)
            .map(|_| (0..n).map(|_| rng.random_range(-3.0..40.0)).collect())
            .collect();
        // reference: step_one in f32 on the separate layout
        let (mut rv, mut rr) = (v0.clone(), r0.clone());
        let ref_spikes: Vec<Vec<u32>> = currents
            .iter()
            .map(|j| {
                (0..n as u32)
                    .filter(|&i| {
                        let i = i as usize;
                        c.step_one(j[i], &mut rv[i], &mut rr[i])
                    })
                    .collect()
            })
            .collect();
        let start = if packed {
            NeuronState {
                voltage: (0..n)
                    .map(|i| if r0[i] >= dt32 { -r0[i] } else { v0[i] })
                    .collect(),
                refractory_time: Vec::new(),
                layout: StateLayout::PackedLif,
            }
        } else {
            NeuronState {
                voltage: v0.clone(),
                refractory_time: r0.clone(),
                layout: StateLayout::Separate,
            }
        };
        let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        let expect_r: Vec<f32> = rr
            .iter()
            .map(|&r| if !packed || r >= dt32 { r } else { 0.0 })
            .collect();
        for (name, f) in kernel_variants_f32() {
            let mut st = start.clone();
            let mut out = StepOutput::default();
            for (k, j) in currents.iter().enumerate() {
                f(&lif, dt, j, &mut st, &mut out);
                assert_eq!(out.spiked, ref_spikes[k], "{name}, case {case}: step {k}");
            }
            let v: Vec<f32> = (0..n).map(|i| st.voltage_at(i)).collect();
            let r: Vec<f32> = (0..n).map(|i| st.refractory_time_at(i)).collect();
            assert_eq!(bits(&v), bits(&rv), "{name}, case {case}: voltage");
            assert_eq!(bits(&r), bits(&expect_r), "{name}, case {case}: refractory");
        }
        assert!(ref_spikes.iter().map(Vec::len).sum::<usize>() > 10_000);
    }
}

/// The fused `f32` encode + step (0–4 dimensions and the general path) gives the same bits as
/// the `f32` encode followed by the `f32` step.
#[test]
fn fused_f32_step_is_bit_identical_to_encode_then_step() {
    use rand::{Rng, SeedableRng};
    let lif = Lif::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let n = 1001;
    for d in 0..=5 {
        let bias: Vec<f32> = (0..n).map(|_| rng.random_range(-2.0..3.0)).collect();
        let enc: Vec<f32> = (0..n * d).map(|_| rng.random_range(-8.0..8.0)).collect();
        let v0: Vec<f32> = (0..n).map(|_| rng.random()).collect();
        // the packed layout (the hand-written AVX2 f32 kernel) for even d, separate for odd
        let start = if d % 2 == 0 {
            lif.init_state(v0.iter().map(|&v| v as f64).collect())
                .to_precision::<f32>()
        } else {
            NeuronState::separate(v0)
        };
        assert_eq!(start.layout == StateLayout::PackedLif, d % 2 == 0);
        let (mut a, mut b) = (start.clone(), start);
        let (mut oa, mut ob) = (StepOutput::default(), StepOutput::default());
        let mut cur = Vec::new();
        let mut total = 0;
        for step in 0..300 {
            let u: Vec<f32> = (0..d)
                .map(|k| ((step * (k + 1)) as f32 * 0.01).sin())
                .collect();
            lif.step_encoded_f32(
                CpuFeatures::detect(),
                0.001,
                &bias,
                &enc,
                &u,
                None,
                &mut cur,
                &mut a,
                &mut oa,
            );
            let mut j = Vec::new();
            encode(&bias, &enc, &u, None, &mut j);
            lif.step_f32(0.001, &j, &mut b, &mut ob);
            assert_eq!(oa.spiked, ob.spiked, "d = {d}, step {step}");
            total += oa.spiked.len();
        }
        assert!(total > 500, "d = {d}: {total} spikes");
        let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a.voltage), bits(&b.voltage), "d = {d}");
    }
}

/// The `f32` step follows the `f64` one on the verified single-neuron trace (the analytic
/// values of `lif_trace_matches_reference_note`) to f32 accuracy.
#[test]
fn f32_lif_trace_matches_the_reference_note_to_f32_accuracy() {
    let lif = Lif::default();
    let dt = 0.001;
    let mut s32 = NeuronState::separate(vec![0.22944f32]);
    let mut s64 = NeuronState::separate(vec![0.22944f64]);
    let (mut o32, mut o64) = (StepOutput::default(), StepOutput::default());
    for (k, j) in [0.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0]
        .into_iter()
        .enumerate()
    {
        lif.step_f32(dt, &[j as f32], &mut s32, &mut o32);
        lif.step(dt, &[j], &mut s64, &mut o64);
        assert_eq!(o32.spiked, o64.spiked, "step {k}");
        let (v32, v64) = (s32.voltage_at(0) as f64, s64.voltage_at(0));
        assert!((v32 - v64).abs() < 1e-6, "step {k}: {v32} vs {v64}");
        let (r32, r64) = (s32.refractory_time_at(0) as f64, s64.refractory_time_at(0));
        assert!((r32 - r64).abs() < 1e-9, "step {k}: r {r32} vs {r64}");
    }
}
