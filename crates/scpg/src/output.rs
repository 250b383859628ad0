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

/// One column of the time-series table.
struct Column {
    name: String,
    values: Vec<f64>,
}

/// The sampled table: named columns of equal length.
fn table(rec: &RunRecord, idx: &[usize]) -> Vec<Column> {
    let mut cols = Vec::new();
    let tr = &rec.trace;
    let mut push = |name: String, f: &dyn Fn(usize) -> f64| {
        cols.push(Column {
            name,
            values: idx.iter().map(|&k| f(k)).collect(),
        })
    };
    push("t_s".into(), &|k| tr.time_s[k]);
    push("drive_left".into(), &|k| tr.drives[k].left);
    push("drive_right".into(), &|k| tr.drives[k].right);
    push("drive_left_scheduled".into(), &|k| rec.scheduled[k].left);
    push("drive_right_scheduled".into(), &|k| rec.scheduled[k].right);
    for j in 0..tr.psi_rad.len() {
        push(format!("psi_{j}_rad"), &|k| tr.psi_rad[j][k]);
    }
    for i in 0..tr.x_hat.len() {
        push(format!("x_hat_{i}"), &|k| tr.x_hat[i][k]);
    }
    for i in 0..tr.x.len() {
        push(format!("x_{i}"), &|k| tr.x[i][k]);
    }
    for i in 0..tr.y.len() {
        push(format!("y_{i}"), &|k| tr.y[i][k]);
    }
    if let Some(b) = &rec.body {
        let s = &b.swim;
        let nj = s.n_joints;
        // Body sample k + 1 is at the same time as trace sample k.
        push("head_x_m".into(), &|k| s.head_position_m[k + 1][0]);
        push("head_y_m".into(), &|k| s.head_position_m[k + 1][1]);
        push("head_yaw_rad".into(), &|k| s.head_yaw_rad[k + 1]);
        push("rz_averaged_rad".into(), &|k| b.averaged_yaw_rad[k + 1]);
        push("com_x_m".into(), &|k| s.com_position_m[k + 1][0]);
        push("com_y_m".into(), &|k| s.com_position_m[k + 1][1]);
        for j in 0..nj {
            push(format!("q_{j}_rad"), &|k| {
                s.joint_angles_rad[(k + 1) * nj + j]
            });
        }
        for j in 0..nj {
            push(format!("q_target_{j}_rad"), &|k| {
                b.active_targets_rad[(k + 1) * nj + j]
            });
        }
        for j in 0..nj {
            push(format!("torque_{j}_nm"), &|k| {
                s.joint_torques_nm[(k + 1) * nj + j]
            });
        }
        push("power_w".into(), &|k| s.mechanical_power_w[k + 1]);
    }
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
