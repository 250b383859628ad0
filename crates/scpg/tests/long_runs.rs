//! Bounded memory on long runs: the time series streamed to disk equal what the in-memory
//! record gives, the record stays within its bound however long the run, and
//! `output.sample_dt_s` bounds the output's size. Maths CPG, so the suite stays short.

use scpg::output::{write_csv, write_npz};
use scpg::scenario::Scenario;
use scpg::sim::{self, NoProgress, RunOutcome};
use scpg::stream::TimeseriesStream;
use scpg::summary;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn scenario(name: &str, extra: &[&str]) -> Scenario {
    let text = scpg::builtin::get(name).expect("built-in scenario");
    let mut set: Vec<String> = vec!["cpg.model=maths".into()];
    set.extend(extra.iter().map(|s| s.to_string()));
    Scenario::from_toml_str(text, &format!("scenarios/{name}.toml"), &set).expect("valid scenario")
}

/// Run `scn` streaming its time series into `dir`, with at most `max_samples` in the record.
fn run_streamed(scn: &Scenario, dir: &Path, max_samples: usize) -> RunOutcome {
    let stop = AtomicBool::new(false);
    let mut series = TimeseriesStream::new(dir, scn.dt_s, scn.output.sample_dt_s);
    let out = sim::run_streamed(
        scn,
        "test",
        true,
        &stop,
        &mut NoProgress,
        Some(&mut series),
        max_samples,
    )
    .expect("run");
    assert!(out.complete, "{}", out.stop_reason);
    series.finish().expect("time series written");
    out
}

/// The arrays of an NPZ file by name: shape and values.
fn npz_arrays(path: &Path) -> BTreeMap<String, (Vec<u64>, Vec<f64>)> {
    let mut a = npyz::npz::NpzArchive::open(path).expect("npz opens");
    let names: Vec<String> = a.array_names().map(|s| s.to_string()).collect();
    names
        .into_iter()
        .map(|n| {
            let arr = a.by_name(&n).unwrap().expect("array present");
            let shape = arr.shape().to_vec();
            let v: Vec<f64> = arr.into_vec().expect("f64 array");
            (n, (shape, v))
        })
        .collect()
}

/// Files in `dir` whose name marks a temporary.
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect()
}

fn csv_rows(path: &Path) -> usize {
    std::fs::read_to_string(path).unwrap().lines().count() - 1
}

/// The streamed CSV and NPZ are byte for byte (CSV) and value for value (NPZ) what
/// `write_csv` / `write_npz` make from the full-rate record, with and without a body.
#[test]
fn streamed_time_series_equal_the_in_memory_ones() {
    for (name, extra) in [
        (
            "s5_barrier_adaptive",
            &["duration_s=3", "output.sample_dt_s=0.004"][..],
        ),
        ("i1_limit_cycle", &["duration_s=2", "analysis.from_s=1"][..]),
    ] {
        let scn = scenario(name, extra);
        let streamed = tempfile::tempdir().unwrap();
        let out = run_streamed(&scn, streamed.path(), sim::RECORD_MAX_SAMPLES);
        assert_eq!(out.record.record_every_steps, 1, "{name}: full rate");
        assert!(temporaries(streamed.path()).is_empty(), "{name}");
        let memory = tempfile::tempdir().unwrap();
        let (csv, npz) = (
            memory.path().join("timeseries.csv"),
            memory.path().join("timeseries.npz"),
        );
        write_csv(&csv, &out.record, scn.output.sample_dt_s).unwrap();
        write_npz(&npz, &out.record, scn.output.sample_dt_s).unwrap();
        let a = std::fs::read(streamed.path().join("timeseries.csv")).unwrap();
        let b = std::fs::read(&csv).unwrap();
        assert!(a == b, "{name}: CSV differs");
        let a = npz_arrays(&streamed.path().join("timeseries.npz"));
        let b = npz_arrays(&npz);
        assert_eq!(
            a.keys().collect::<Vec<_>>(),
            b.keys().collect::<Vec<_>>(),
            "{name}"
        );
        for (k, (sa, va)) in &a {
            let (sb, vb) = &b[k];
            assert_eq!(sa, sb, "{name}: shape of {k}");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert!(bits(va) == bits(vb), "{name}: values of {k}");
        }
        if name.starts_with("s5") {
            assert!(a.contains_key("shape") && a.contains_key("q_target_7_rad"));
        }
    }
}

#[test]
fn record_every_steps_keeps_the_record_within_its_bound() {
    assert_eq!(sim::record_every_steps(120_000, 5, 120_000), 1);
    assert_eq!(sim::record_every_steps(120_001, 5, 120_000), 5);
    assert_eq!(sim::record_every_steps(3_600_000, 5, 120_000), 30);
    assert_eq!(sim::record_every_steps(36_000_000, 50, 120_000), 300);
    assert_eq!(sim::record_every_steps(1000, 1, 300), 4);
    for n in [1usize, 7, 999, 1000, 1001, 123_457, 3_600_000] {
        for out in [1usize, 3, 5, 50] {
            let m = sim::record_every_steps(n, out, 1000);
            assert!(n / m <= 1000, "{n} {out} {m}");
            assert!(m == 1 || m.is_multiple_of(out), "{n} {out} {m}");
        }
    }
}

/// A run longer than the bound keeps at most that many samples (body, trace, shapes), while the
/// streamed CSV still has every output sample; the summary says its metrics are thinned.
#[test]
fn a_long_run_keeps_a_bounded_record_and_a_complete_stream() {
    let max = 1000;
    let scn = scenario("s2_straight", &["duration_s=30"]);
    let dir = tempfile::tempdir().unwrap();
    let out = run_streamed(&scn, dir.path(), max);
    let rec = &out.record;
    // 30 000 steps, output every 5: every 5·ceil(30 000 / 5000) = 30 steps.
    assert_eq!(rec.record_every_steps, 30);
    assert!((rec.dt_s - 0.03).abs() < 1e-12);
    assert!(rec.trace.len() <= max && rec.scheduled.len() == rec.trace.len());
    let b = rec.body.as_ref().unwrap();
    assert!(b.swim.len() <= max + 1 && b.averaged_yaw_rad.len() == b.swim.len());
    assert!(b.shape.len() <= max + 1, "{}", b.shape.len());
    assert_eq!(csv_rows(&dir.path().join("timeseries.csv")), 30_000 / 5);
    let npz = npz_arrays(&dir.path().join("timeseries.npz"));
    assert_eq!(npz["t_s"].0, vec![6000]);
    assert_eq!(npz["shape"].0, vec![6001, 9, 3]);
    let s = summary::summarize(&out, &scn);
    assert!(
        s.notes.iter().any(|n| n.contains("thinned")),
        "{:?}",
        s.notes
    );
    // The thinned record still measures the gait and the swim: 0.9 Hz at drive 3.
    assert!(
        (s.frequency_hz.unwrap() - 0.9).abs() < 0.02,
        "{:?}",
        s.frequency_hz
    );
    assert!(
        s.forward_speed_mps.unwrap() > 0.2,
        "{:?}",
        s.forward_speed_mps
    );
    assert!(s.max_heading_error_deg.unwrap() < 10.0);
    assert!(temporaries(dir.path()).is_empty());
    // What is streamed does not depend on the record's bound.
    let full = tempfile::tempdir().unwrap();
    let out_full = run_streamed(&scn, full.path(), sim::RECORD_MAX_SAMPLES);
    assert_eq!(out_full.record.record_every_steps, 1);
    let csv = |d: &Path| std::fs::read(d.join("timeseries.csv")).unwrap();
    assert!(
        csv(dir.path()) == csv(full.path()),
        "timeseries.csv depends on the record's bound"
    );
    assert!(
        npz_arrays(&dir.path().join("timeseries.npz"))
            == npz_arrays(&full.path().join("timeseries.npz"))
    );
}

/// `output.sample_dt_s` sets the rows on disk: ten times the interval, a tenth of the rows.
#[test]
fn sample_dt_bounds_the_output_size() {
    let mut sizes = Vec::new();
    for dt in ["0.005", "0.05"] {
        let scn = scenario(
            "s2_straight",
            &["duration_s=5", &format!("output.sample_dt_s={dt}")],
        );
        let dir = tempfile::tempdir().unwrap();
        run_streamed(&scn, dir.path(), sim::RECORD_MAX_SAMPLES);
        let csv = dir.path().join("timeseries.csv");
        let rows = csv_rows(&csv);
        let every = (scn.output.sample_dt_s / scn.dt_s).round() as usize;
        assert_eq!(rows, scn.n_steps() / every, "sample_dt_s = {dt}");
        let npz = npz_arrays(&dir.path().join("timeseries.npz"));
        assert_eq!(npz["t_s"].0, vec![rows as u64]);
        sizes.push(
            std::fs::metadata(&csv).unwrap().len()
                + std::fs::metadata(dir.path().join("timeseries.npz"))
                    .unwrap()
                    .len(),
        );
    }
    assert!(sizes[1] * 8 < sizes[0], "{sizes:?}");
}

/// A stream dropped before `finish` (a failed run) leaves no temporary and no half file.
#[test]
fn an_unfinished_stream_leaves_nothing_behind() {
    use scpg::sim::StepSink;
    let dir = tempfile::tempdir().unwrap();
    {
        let mut series = TimeseriesStream::new(dir.path(), 0.001, 0.005);
        series.start(16, 8, None);
        assert!(!temporaries(dir.path()).is_empty());
    }
    assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none());
}
