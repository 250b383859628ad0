//! `timeseries.csv` and `timeseries.npz` streamed to disk as the run goes, so that their size
//! does not bound the run's length by memory (docs/scenarios.md, `[output]`).
//!
//! Every `output.sample_dt_s` (rounded to whole steps, as [`crate::output::sample_indices`])
//! the loop's step becomes one row: the CSV row goes straight to `.timeseries.csv.tmp`, the
//! values to a spool of column-major blocks (`.timeseries.npz.columns.tmp`), the robot's shape to
//! `.timeseries.npz.shape.tmp`. [`TimeseriesStream::finish`] renames the CSV into place and
//! writes the NPZ from the spools (each column read back block by block), then removes them; a
//! stream dropped unfinished (an error, a failed build) removes every temporary file. The
//! columns, their order and the number formatting are those of [`crate::output::write_csv`] /
//! [`crate::output::write_npz`] on the full-rate record (tested bit for bit).

use crate::output::{column_names, FileWrite, Temporary};
use crate::sim::{shape_of, StepSink};
use anyhow::{anyhow, Context, Result};
use cpg::{CpgOutput, Drives};
use npyz::WriterBuilder;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use swim::{RobotModel, Sensors};

/// Rows per block of the column spool (one block in memory: columns × rows × 8 bytes).
const BLOCK_ROWS: usize = 4096;

/// A temporary file beside its final name (`.<name>.tmp`), removed on drop unless renamed.
struct TempFile {
    /// The registered temporary (removed on drop unless renamed, and by
    /// `output::remove_temporary_files` before an immediate exit).
    tmp: Option<Temporary>,
    path: PathBuf,
    out: Option<BufWriter<File>>,
}

impl TempFile {
    fn create(path: PathBuf) -> Result<Self> {
        let (tmp, f) = Temporary::create(path.clone())?;
        Ok(TempFile {
            tmp: Some(tmp),
            path,
            out: Some(BufWriter::new(f)),
        })
    }

    fn writer(&mut self) -> &mut BufWriter<File> {
        self.out.as_mut().expect("temporary file is open")
    }

    /// Flush, sync and rename to `to`.
    fn commit(mut self, to: &Path) -> Result<()> {
        let w = self.out.take().expect("temporary file is open");
        w.into_inner()
            .map_err(|e| anyhow!("flushing {}: {e}", self.path.display()))?
            .sync_all()
            .with_context(|| format!("syncing {}", self.path.display()))?;
        self.tmp
            .take()
            .expect("temporary file is registered")
            .rename(to)
    }

    /// Flush and reopen for reading from the start.
    fn reader(&mut self) -> Result<BufReader<File>> {
        self.writer()
            .flush()
            .with_context(|| format!("flushing {}", self.path.display()))?;
        let f =
            File::open(&self.path).with_context(|| format!("reading {}", self.path.display()))?;
        Ok(BufReader::with_capacity(1 << 16, f))
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        // close before `tmp`'s own drop removes the file
        self.out.take();
    }
}

/// Rows of f64 kept on disk in column-major blocks of [`BLOCK_ROWS`] rows, so that a column
/// can be read back in order with one read per block.
struct ColumnSpool {
    file: TempFile,
    n_cols: usize,
    /// The block being filled, column-major: `block[c * BLOCK_ROWS + r]`.
    block: Vec<f64>,
    rows_in_block: usize,
    full_blocks: usize,
}

impl ColumnSpool {
    fn new(file: TempFile, n_cols: usize) -> Self {
        ColumnSpool {
            file,
            n_cols,
            block: vec![0.0; n_cols * BLOCK_ROWS],
            rows_in_block: 0,
            full_blocks: 0,
        }
    }

    fn rows(&self) -> usize {
        self.full_blocks * BLOCK_ROWS + self.rows_in_block
    }

    fn push(&mut self, row: &[f64]) -> std::io::Result<()> {
        debug_assert_eq!(row.len(), self.n_cols);
        for (c, v) in row.iter().enumerate() {
            self.block[c * BLOCK_ROWS + self.rows_in_block] = *v;
        }
        self.rows_in_block += 1;
        if self.rows_in_block == BLOCK_ROWS {
            self.write_block()?;
            self.full_blocks += 1;
            self.rows_in_block = 0;
        }
        Ok(())
    }

    /// Write the block being filled (its `rows_in_block` rows of each column).
    fn write_block(&mut self) -> std::io::Result<()> {
        let n = self.rows_in_block;
        let w = self.file.writer();
        for c in 0..self.n_cols {
            for v in &self.block[c * BLOCK_ROWS..c * BLOCK_ROWS + n] {
                w.write_all(&v.to_le_bytes())?;
            }
        }
        Ok(())
    }

    /// Write the last, partial block; afterwards only [`ColumnSpool::column`] may be called.
    fn close(&mut self) -> std::io::Result<()> {
        if self.rows_in_block > 0 {
            self.write_block()?;
        }
        Ok(())
    }

    /// Call `f` with every value of column `c`, in row order (after [`ColumnSpool::close`]).
    fn column(
        &self,
        r: &mut BufReader<File>,
        c: usize,
        mut f: impl FnMut(f64) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        let mut bytes = Vec::new();
        let blocks = self.full_blocks + usize::from(self.rows_in_block > 0);
        for b in 0..blocks {
            let rows = if b < self.full_blocks {
                BLOCK_ROWS
            } else {
                self.rows_in_block
            };
            let at = (b * self.n_cols * BLOCK_ROWS + c * rows) * 8;
            r.seek(SeekFrom::Start(at as u64))?;
            bytes.resize(rows * 8, 0);
            r.read_exact(&mut bytes)?;
            for x in bytes.chunks_exact(8) {
                f(f64::from_le_bytes(x.try_into().expect("8 bytes")))?;
            }
        }
        Ok(())
    }
}

/// The robot's shape samples: rows of [t (s), then per segment x (m), y (m), yaw (rad)].
struct ShapeSpool {
    file: TempFile,
    n_segments: usize,
    rows: usize,
}

impl ShapeSpool {
    fn push(&mut self, s: &Sensors) -> std::io::Result<()> {
        let w = self.file.writer();
        w.write_all(&s.time_s.to_le_bytes())?;
        for p in shape_of(s) {
            for v in p {
                w.write_all(&v.to_le_bytes())?;
            }
        }
        self.rows += 1;
        Ok(())
    }
}

/// The body's columns: its joint count and the robot's shape spool.
struct BodyColumns {
    n_joints: usize,
    shape: ShapeSpool,
}

/// `timeseries.csv` and `timeseries.npz` of one run folder, written as the loop runs (a
/// [`StepSink`]); see the module docs. An I/O error is kept, ends the writing, and is returned
/// by [`TimeseriesStream::finish`].
pub struct TimeseriesStream {
    dir: PathBuf,
    /// Write a row every this many steps.
    every: usize,
    names: Vec<String>,
    csv: Option<TempFile>,
    columns: Option<ColumnSpool>,
    body: Option<BodyColumns>,
    row: Vec<f64>,
    line: String,
    error: Option<anyhow::Error>,
}

impl TimeseriesStream {
    /// A stream into `dir` for a run of step `dt_s` sampled every `sample_dt_s` (both s);
    /// the files are created when the loop starts ([`StepSink::start`]).
    pub fn new(dir: &Path, dt_s: f64, sample_dt_s: f64) -> Self {
        TimeseriesStream {
            dir: dir.to_path_buf(),
            every: ((sample_dt_s / dt_s).round() as usize).max(1),
            names: Vec::new(),
            csv: None,
            columns: None,
            body: None,
            row: Vec::new(),
            line: String::new(),
            error: None,
        }
    }

    /// Rows written so far.
    pub fn rows(&self) -> usize {
        self.columns.as_ref().map_or(0, |c| c.rows())
    }

    fn tmp(&self, name: &str) -> PathBuf {
        self.dir.join(format!(".{name}.tmp"))
    }

    fn open(
        &mut self,
        n_osc: usize,
        n_joints: usize,
        body: Option<(&RobotModel, &Sensors)>,
    ) -> Result<()> {
        let body_joints = body.map(|(model, _)| model.n_joints());
        let names = column_names(n_joints, n_osc, body_joints);
        if let Some((model, s)) = body {
            let nj = model.n_joints();
            let mut shape = ShapeSpool {
                file: TempFile::create(self.tmp("timeseries.npz.shape"))?,
                n_segments: s.segments.len(),
                rows: 0,
            };
            shape.push(s)?;
            self.body = Some(BodyColumns {
                n_joints: nj,
                shape,
            });
        }
        let mut csv = TempFile::create(self.tmp("timeseries.csv"))?;
        writeln!(csv.writer(), "{}", names.join(","))?;
        self.csv = Some(csv);
        self.columns = Some(ColumnSpool::new(
            TempFile::create(self.tmp("timeseries.npz.columns"))?,
            names.len(),
        ));
        self.names = names;
        Ok(())
    }

    fn write_row(
        &mut self,
        k: usize,
        out: &CpgOutput,
        drives: Drives,
        scheduled: Drives,
        body: Option<(&Sensors, f64)>,
    ) -> Result<()> {
        let (Some(csv), Some(cols)) = (self.csv.as_mut(), self.columns.as_mut()) else {
            return Ok(());
        };
        let row = &mut self.row;
        row.clear();
        row.extend([
            out.time_s,
            drives.left,
            drives.right,
            scheduled.left,
            scheduled.right,
        ]);
        row.extend_from_slice(&out.psi_rad);
        row.extend_from_slice(&out.x_hat);
        row.extend(out.state.iter().map(|s| s[0]));
        row.extend(out.state.iter().map(|s| s[1]));
        if let (Some(b), Some((s, rz))) = (self.body.as_mut(), body) {
            let nj = b.n_joints;
            row.extend([
                s.head_position_m[0],
                s.head_position_m[1],
                s.head_yaw_rad,
                rz,
                s.com_position_m[0],
                s.com_position_m[1],
            ]);
            row.extend_from_slice(&s.joint_angles_rad[..nj]);
            row.extend_from_slice(&s.joint_targets_rad[..nj]);
            row.extend_from_slice(&s.joint_torques_nm[..nj]);
            row.push(s.mechanical_power_w);
            if (k + 1).is_multiple_of(self.every) {
                b.shape.push(s)?;
            }
        }
        if row.len() != self.names.len() {
            anyhow::bail!(
                "time-series row of step {} has {} values for {} columns",
                k + 1,
                row.len(),
                self.names.len()
            );
        }
        let line = &mut self.line;
        line.clear();
        for (i, v) in row.iter().enumerate() {
            if i > 0 {
                line.push(',');
            }
            line.push_str(&format!("{v}"));
        }
        writeln!(csv.writer(), "{line}")?;
        cols.push(row)?;
        Ok(())
    }

    /// True once the loop has started the stream (a run stopped during its build never does).
    pub fn started(&self) -> bool {
        self.csv.is_some() || self.error.is_some()
    }

    /// Put `timeseries.csv` and `timeseries.npz` in place (the latter built from the spools),
    /// remove the temporaries, and return the first error of the run's writing, if any.
    pub fn finish(mut self) -> Result<()> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let (Some(csv), Some(mut cols)) = (self.csv.take(), self.columns.take()) else {
            anyhow::bail!("the time series were never started (no loop ran)");
        };
        let csv_path = self.dir.join("timeseries.csv");
        csv.commit(&csv_path).context(FileWrite(csv_path.clone()))?;
        let npz_path = self.dir.join("timeseries.npz");
        self.write_npz(&mut cols, &npz_path)
            .context(FileWrite(npz_path.clone()))
    }

    fn write_npz(&mut self, cols: &mut ColumnSpool, path: &Path) -> Result<()> {
        cols.close()?;
        let n = cols.rows() as u64;
        let mut tmp = TempFile::create(self.tmp("timeseries.npz"))?;
        {
            let mut npz = npyz::npz::NpzWriter::new(tmp.writer());
            let mut r = cols.file.reader()?;
            for (c, name) in self.names.iter().enumerate() {
                let mut a = npz
                    .array::<f64>(name, Default::default())?
                    .default_dtype()
                    .shape(&[n])
                    .begin_nd()?;
                cols.column(&mut r, c, |v| a.push(&v))?;
                a.finish()?;
            }
            if let Some(b) = self.body.as_mut() {
                let s = &mut b.shape;
                let width = 1 + 3 * s.n_segments;
                let mut a = npz
                    .array::<f64>("shape", Default::default())?
                    .default_dtype()
                    .shape(&[s.rows as u64, s.n_segments as u64, 3])
                    .begin_nd()?;
                let mut r = s.file.reader()?;
                let mut buf = vec![0u8; width * 8];
                for _ in 0..s.rows {
                    r.read_exact(&mut buf)?;
                    for x in buf[8..].chunks_exact(8) {
                        a.push(&f64::from_le_bytes(x.try_into().expect("8 bytes")))?;
                    }
                }
                a.finish()?;
                let mut a = npz
                    .array::<f64>("shape_t_s", Default::default())?
                    .default_dtype()
                    .shape(&[s.rows as u64])
                    .begin_nd()?;
                let mut r = s.file.reader()?;
                for _ in 0..s.rows {
                    r.read_exact(&mut buf)?;
                    a.push(&f64::from_le_bytes(buf[..8].try_into().expect("8 bytes")))?;
                }
                a.finish()?;
            }
            npz.zip_writer().finish()?;
        }
        tmp.commit(path)
    }
}

impl StepSink for TimeseriesStream {
    /// A live run's reset: the temporaries written so far are removed (dropped), and the next
    /// [`StepSink::start`] opens new ones.
    fn restart(&mut self) {
        let every = self.every;
        *self = TimeseriesStream {
            every,
            ..TimeseriesStream::new(&self.dir, 1.0, 1.0)
        };
    }

    fn start(
        &mut self,
        n_oscillators: usize,
        n_joints: usize,
        body: Option<(&RobotModel, &Sensors)>,
    ) {
        if self.error.is_none() {
            if let Err(e) = self.open(n_oscillators, n_joints, body) {
                let csv = FileWrite(self.dir.join("timeseries.csv"));
                self.error = Some(e.context("starting the time series").context(csv));
            }
        }
    }

    fn step(
        &mut self,
        k: usize,
        out: &CpgOutput,
        drives: Drives,
        scheduled: Drives,
        body: Option<(&Sensors, f64)>,
    ) {
        if self.error.is_some() || !(k + 1).is_multiple_of(self.every) {
            return;
        }
        if let Err(e) = self.write_row(k, out, drives, scheduled, body) {
            // the row goes to the CSV and to the NPZ's column spool: named by the CSV
            let csv = FileWrite(self.dir.join("timeseries.csv"));
            self.error = Some(e.context("streaming the time series").context(csv));
            // Stop writing: the temporaries are removed when the stream is dropped.
            self.csv = None;
            self.columns = None;
            self.body = None;
        }
    }
}
