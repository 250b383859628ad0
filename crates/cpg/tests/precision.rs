//! The paper CPG (2000 neurons per ensemble) in nef's float32 mode against the float64 model,
//! same network seeds: the gait must not depend on the precision (issue: frequency within 1 %,
//! Ψ amplitude within 3 %).
//!
//! Spiking builds use a decoder cache under the test target dir (decoders are solved in f64 for
//! both precisions, so the two share its entries; bits are the same without it).

use cpg::metrics::gait_report;
use cpg::{
    run, BackendChoice, CpgInputs, CpgParams, Drives, InitialState, SpikingCpg, SpikingOptions,
};
use nef::{CachePolicy, Precision};

const DT: f64 = 0.001;

fn cache() -> CachePolicy {
    CachePolicy::Dir(std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("cpg-decoders"))
}

#[test]
fn paper_cpg_in_f32_keeps_the_f64_gait() {
    let mut p = CpgParams::paper();
    p.network.neurons_per_ensemble = 2000;
    let seconds = 10.0;
    for seed in [1u64, 2, 3] {
        let inputs = CpgInputs::constant(
            Drives::both(3.0),
            InitialState::Random { seed, radius: 0.5 },
        );
        let report = |precision: Precision| {
            let opts = SpikingOptions {
                seed,
                backend: BackendChoice::cpu_with_precision(Some(2), cache(), precision),
                ..Default::default()
            };
            let mut m = SpikingCpg::new(p.clone(), inputs.clone(), DT, opts).unwrap();
            let tr = run(&mut m, &inputs, seconds).unwrap();
            (gait_report(&tr, 5.0, seconds).unwrap(), m.counters().spikes)
        };
        let (r64, spikes64) = report(Precision::F64);
        let (r32, spikes32) = report(Precision::F32);
        eprintln!(
            "seed {seed}: f {:.5} (f32) vs {:.5} Hz (f64); Ψ amp {:.4?} vs {:.4?}; spikes {spikes32} vs {spikes64}",
            r32.frequency_hz, r64.frequency_hz, r32.psi_amplitude_rad, r64.psi_amplitude_rad
        );
        // the precision is used (the spike trains differ) ...
        assert_ne!(
            spikes32, spikes64,
            "seed {seed}: f32 and f64 gave the same spikes"
        );
        // ... and the gait is the same within the bounds
        let rel = |a: f64, b: f64| ((a - b) / b).abs();
        assert!(
            rel(r32.frequency_hz, r64.frequency_hz) <= 0.01,
            "seed {seed}: frequency {} (f32) vs {} (f64)",
            r32.frequency_hz,
            r64.frequency_hz
        );
        assert!(r64.frequency_hz > 0.5, "seed {seed}: no oscillation");
        for (k, (a, b)) in r32
            .psi_amplitude_rad
            .iter()
            .zip(&r64.psi_amplitude_rad)
            .enumerate()
        {
            assert!(
                rel(*a, *b) <= 0.03,
                "seed {seed}, joint {k}: Ψ amplitude {a} (f32) vs {b} (f64)"
            );
        }
    }
}
