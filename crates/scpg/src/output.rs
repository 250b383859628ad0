//! Run-folder files: atomic writes (temporary name, then rename), time series as CSV and NPZ.
//!
//! Time series are sampled every `output.sample_dt_s` from the full-rate (dt) record. Column
//! names carry their units; oscillator i is even = left, segment i / 2; joint 0 is the head joint.
//! A run's own files are streamed as it goes ([`crate::stream`], same columns and bits);
//! [`write_csv`] and [`write_npz`] write them from a record.

use crate::sim::RunRecord;
use anyhow::{Context, Result};
use npyz::WriterBuilder;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Temporary files being written now (created, not yet renamed or removed): what
/// [`remove_temporary_files`] deletes when the process must exit at once (a second Ctrl-C).
static TEMPORARY_FILES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn temporary_files() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic while the lock was held cannot leave the list inconsistent (push / retain only).
    TEMPORARY_FILES
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Held by [`remove_temporary_files`]: while it lives no temporary file is created or renamed.
pub struct TemporaryFilesLock(#[allow(dead_code)] std::sync::MutexGuard<'static, Vec<PathBuf>>);

/// Remove every temporary file now being written, and keep new ones from being created until
/// the process exits: for a handler that ends the process at once (it calls
/// `std::process::exit` while the returned lock is alive). Files already renamed are whole.
pub fn remove_temporary_files() -> TemporaryFilesLock {
    let mut list = temporary_files();
    for tmp in list.drain(..) {
        let _ = std::fs::remove_file(&tmp);
    }
    TemporaryFilesLock(list)
}

/// A temporary file of [`write_atomic`]: removed when dropped unless it was renamed.
pub(crate) struct Temporary {
    path: PathBuf,
    renamed: bool,
}

impl Temporary {
    /// Create `path` (registered, so an immediate exit removes it).
    pub(crate) fn create(path: PathBuf) -> Result<(Self, std::fs::File)> {
        let mut list = temporary_files();
        let f =
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        list.push(path.clone());
        Ok((
            Temporary {
                path,
                renamed: false,
            },
            f,
        ))
    }

    /// Rename onto `target`.
    pub(crate) fn rename(mut self, target: &Path) -> Result<()> {
        let mut list = temporary_files();
        std::fs::rename(&self.path, target)
            .with_context(|| format!("renaming {} to {}", self.path.display(), target.display()))?;
        self.renamed = true;
        list.retain(|p| p != &self.path);
        Ok(())
    }
}

impl Drop for Temporary {
    fn drop(&mut self) {
        if !self.renamed {
            let mut list = temporary_files();
            let _ = std::fs::remove_file(&self.path);
            list.retain(|p| p != &self.path);
        }
    }
}

/// The context of every [`write_atomic`] error: the file that could not be written (find it
/// with `anyhow::Error::downcast_ref::<FileWrite>()`).
#[derive(Debug, Clone)]
pub struct FileWrite(pub PathBuf);

impl std::fmt::Display for FileWrite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "writing {}", self.0.display())
    }
}

/// Write a file atomically: the bytes go to `.<name>.tmp` beside it, which is then renamed, so
/// the file is either absent or whole. On any error (e.g. a full disk) the temporary file is
/// removed and the error's context is [`FileWrite`] naming `path`.
pub fn write_atomic(path: &Path, write: impl FnOnce(&mut dyn Write) -> Result<()>) -> Result<()> {
    write_through_temporary(path, write).context(FileWrite(path.to_path_buf()))
}

/// [`write_atomic`] without its context.
fn write_through_temporary(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> Result<()>,
) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "file".into());
    let (tmp, f) = Temporary::create(dir.join(format!(".{name}.tmp")))?;
    let mut w = std::io::BufWriter::new(f);
    write(&mut w)?;
    w.flush()?;
    w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    tmp.rename(path)
}

/// Write bytes atomically.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| Ok(w.write_all(bytes)?))
}

/// Indices into the trace (CPG samples at t = (k + 1)·dt) of the output samples.
pub fn sample_indices(rec: &RunRecord, sample_dt_s: f64) -> Vec<usize> {
    let every = ((sample_dt_s / rec.dt_s).round() as usize).max(1);
    (0..rec.trace.len())
        .filter(|k| (k + 1) % every == 0)
        .collect()
}

/// The time-series columns, in order, with their units: time, drives, Ψ per joint, x̂, x, y per
/// oscillator, and with a body (`body_joints` = its joints) the head, R_z, CoM, joint angles,
/// targets, torques and power. The one list of them: the record's table ([`write_csv`],
/// [`write_npz`]) and the streamed files ([`crate::stream`]) both name their columns from it.
pub fn column_names(n_joints: usize, n_osc: usize, body_joints: Option<usize>) -> Vec<String> {
    let mut names: Vec<String> = [
        "t_s",
        "drive_left",
        "drive_right",
        "drive_left_scheduled",
        "drive_right_scheduled",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    names.extend((0..n_joints).map(|j| format!("psi_{j}_rad")));
    names.extend((0..n_osc).map(|i| format!("x_hat_{i}")));
    names.extend((0..n_osc).map(|i| format!("x_{i}")));
    names.extend((0..n_osc).map(|i| format!("y_{i}")));
    if let Some(nj) = body_joints {
        names.extend(
            [
                "head_x_m",
                "head_y_m",
                "head_yaw_rad",
                "rz_averaged_rad",
                "com_x_m",
                "com_y_m",
            ]
            .iter()
            .map(|s| s.to_string()),
        );
        names.extend((0..nj).map(|j| format!("q_{j}_rad")));
        names.extend((0..nj).map(|j| format!("q_target_{j}_rad")));
        names.extend((0..nj).map(|j| format!("torque_{j}_nm")));
        names.push("power_w".into());
    }
    names
}

/// One column of the time-series table.
struct Column {
    name: String,
    values: Vec<f64>,
}

/// The sampled table: named columns of equal length, named by [`column_names`] in its order.
fn table(rec: &RunRecord, idx: &[usize]) -> Vec<Column> {
    let tr = &rec.trace;
    let body_joints = rec.body.as_ref().map(|b| b.swim.n_joints);
    let mut names = column_names(tr.psi_rad.len(), tr.x_hat.len(), body_joints).into_iter();
    let mut cols = Vec::new();
    let mut push = |f: &dyn Fn(usize) -> f64| {
        cols.push(Column {
            name: names.next().expect("a name for every column"),
            values: idx.iter().map(|&k| f(k)).collect(),
        })
    };
    push(&|k| tr.time_s[k]);
    push(&|k| tr.drives[k].left);
    push(&|k| tr.drives[k].right);
    push(&|k| rec.scheduled[k].left);
    push(&|k| rec.scheduled[k].right);
    for j in 0..tr.psi_rad.len() {
        push(&|k| tr.psi_rad[j][k]);
    }
    for i in 0..tr.x_hat.len() {
        push(&|k| tr.x_hat[i][k]);
    }
    for i in 0..tr.x.len() {
        push(&|k| tr.x[i][k]);
    }
    for i in 0..tr.y.len() {
        push(&|k| tr.y[i][k]);
    }
    if let Some(b) = &rec.body {
        let s = &b.swim;
        let nj = s.n_joints;
        // Body sample k + 1 is at the same time as trace sample k.
        push(&|k| s.head_position_m[k + 1][0]);
        push(&|k| s.head_position_m[k + 1][1]);
        push(&|k| s.head_yaw_rad[k + 1]);
        push(&|k| b.averaged_yaw_rad[k + 1]);
        push(&|k| s.com_position_m[k + 1][0]);
        push(&|k| s.com_position_m[k + 1][1]);
        for j in 0..nj {
            push(&|k| s.joint_angles_rad[(k + 1) * nj + j]);
        }
        for j in 0..nj {
            push(&|k| b.active_targets_rad[(k + 1) * nj + j]);
        }
        for j in 0..nj {
            push(&|k| s.joint_torques_nm[(k + 1) * nj + j]);
        }
        push(&|k| s.mechanical_power_w[k + 1]);
    }
    debug_assert!(names.next().is_none(), "a column for every name");
    cols
}

/// Write `timeseries.csv` (header row with units in the names, one row per sample).
pub fn write_csv(path: &Path, rec: &RunRecord, sample_dt_s: f64) -> Result<()> {
    let idx = sample_indices(rec, sample_dt_s);
    let cols = table(rec, &idx);
    write_atomic(path, |w| {
        let header: Vec<&str> = cols.iter().map(|c| c.name.as_str()).collect();
        writeln!(w, "{}", header.join(","))?;
        let mut line = String::new();
        for r in 0..idx.len() {
            line.clear();
            for (i, c) in cols.iter().enumerate() {
                if i > 0 {
                    line.push(',');
                }
                line.push_str(&format!("{}", c.values[r]));
            }
            writeln!(w, "{line}")?;
        }
        Ok(())
    })
}

/// Write `timeseries.npz`: one array per CSV column, plus `shape` (samples × segments × [x, y, yaw])
/// with `shape_t_s`, readable with `numpy.load`.
pub fn write_npz(path: &Path, rec: &RunRecord, sample_dt_s: f64) -> Result<()> {
    let idx = sample_indices(rec, sample_dt_s);
    let cols = table(rec, &idx);
    write_atomic(path, |w| {
        let mut buf = std::io::Cursor::new(Vec::new());
        {
            let mut npz = npyz::npz::NpzWriter::new(&mut buf);
            for c in &cols {
                let mut a = npz
                    .array::<f64>(&c.name, Default::default())?
                    .default_dtype()
                    .shape(&[c.values.len() as u64])
                    .begin_nd()?;
                a.extend(c.values.iter().copied())?;
                a.finish()?;
            }
            if let Some(b) = &rec.body {
                let nseg = b.shape.first().map_or(0, |s| s.len());
                let mut a = npz
                    .array::<f64>("shape", Default::default())?
                    .default_dtype()
                    .shape(&[b.shape.len() as u64, nseg as u64, 3])
                    .begin_nd()?;
                a.extend(
                    b.shape
                        .iter()
                        .flat_map(|s| s.iter().flat_map(|p| p.iter().copied())),
                )?;
                a.finish()?;
                let mut a = npz
                    .array::<f64>("shape_t_s", Default::default())?
                    .default_dtype()
                    .shape(&[b.shape_time_s.len() as u64])
                    .begin_nd()?;
                a.extend(b.shape_time_s.iter().copied())?;
                a.finish()?;
            }
            npz.zip_writer().finish()?;
        }
        w.write_all(buf.get_ref())?;
        Ok(())
    })
}
