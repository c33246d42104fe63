//! Recording state samples to CSV (PlotJuggler-readable: the first column is `time_s`, the
//! header names carry the units) and reading such a file back for plots and metrics.

use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;
use std::time::Instant;

use osif_msgs::{DOF, StateV3};

use crate::client::{Client, DRAIN_BUDGET, POLL_INTERVAL, StateStream};
use crate::error::Error;

/// The columns every file has, in order. Units: `_s` seconds, `_n` newtons, `_m` metres,
/// `_n_per_m` N/m, `_n_s_per_m` N s/m, `_m_per_s` m/s, `_rad`, `_rad_per_s`, `_nm` N m, `_ns`
/// nanoseconds; codes are the raw wire `u32`s (osif-msgs). Forces follow `StateV3`: the wrench
/// the environment exerts on the robot, in the base frame O; `f_hat_n` is the scalar contact
/// force (>= 0 pressing).
pub const BASE_COLUMNS: &[&str] = &[
    "time_s",
    "seq",
    "robot_state",
    "task_id",
    "task_phase",
    "task_outcome",
    "fault_code",
    "mode",
    "phase_switches",
    "alpha",
    "f_hat_n",
    "f_ext_hat_x_n",
    "f_ext_hat_y_n",
    "f_ext_hat_z_n",
    "k_t_n_per_m",
    "d_t_n_s_per_m",
    "z_c_m",
    "tcp_x_m",
    "tcp_y_m",
    "tcp_z_m",
    "tcp_vx_m_per_s",
    "tcp_vy_m_per_s",
    "tcp_vz_m_per_s",
    "dir_x",
    "dir_y",
    "dir_z",
    "axis_pos_m",
];

/// The ground-truth columns, present when the first sample has a ground truth (simulation).
pub const TRUTH_COLUMNS: &[&str] = &["f_true_x_n", "f_true_y_n", "f_true_z_n", "f_true_axis_n"];

/// The per-joint columns (`q1_rad` .. `q7_rad`, `dq1_rad_per_s` .., `tau_cmd1_nm` ..) and the
/// timing counters, after the ground truth.
fn tail_columns() -> Vec<String> {
    let mut v = Vec::new();
    for j in 1..=DOF {
        v.push(format!("q{j}_rad"));
    }
    for j in 1..=DOF {
        v.push(format!("dq{j}_rad_per_s"));
    }
    for j in 1..=DOF {
        v.push(format!("tau_cmd{j}_nm"));
    }
    for c in [
        "lease_holder_id",
        "cycles",
        "missed_deadlines",
        "last_compute_ns",
        "last_wake_latency_ns",
    ] {
        v.push(c.to_owned());
    }
    v
}

/// The header line (without newline) of a file with or without ground truth.
#[must_use]
pub fn header(with_truth: bool) -> String {
    let mut cols: Vec<String> = BASE_COLUMNS.iter().map(|c| (*c).to_owned()).collect();
    if with_truth {
        cols.extend(TRUTH_COLUMNS.iter().map(|c| (*c).to_owned()));
    }
    cols.extend(tail_columns());
    cols.join(",")
}

/// Writes state samples as CSV rows through a `BufWriter`. The header is written with the first
/// sample (it depends on whether that sample has a ground truth).
#[derive(Debug)]
pub struct CsvWriter<W: Write> {
    out: BufWriter<W>,
    with_truth: Option<bool>,
    rows: u64,
    what: String,
}

/// A non-finite value as `nan` (PlotJuggler and most CSV readers take it).
fn num(out: &mut impl Write, v: f64) -> std::io::Result<()> {
    if v.is_finite() {
        write!(out, ",{v}")
    } else {
        out.write_all(b",nan")
    }
}

impl CsvWriter<std::fs::File> {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, Error> {
        let what = format!("write {}", path.display());
        let file = std::fs::File::create(path).map_err(Error::io(what.clone()))?;
        Ok(Self::new(file, what))
    }
}

impl<W: Write> CsvWriter<W> {
    /// Writes to `inner`; `what` names it in errors.
    pub fn new(inner: W, what: impl Into<String>) -> Self {
        Self {
            out: BufWriter::with_capacity(1 << 16, inner),
            with_truth: None,
            rows: 0,
            what: what.into(),
        }
    }

    /// Rows written.
    #[must_use]
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Appends one sample.
    pub fn write_state(&mut self, s: &StateV3) -> Result<(), Error> {
        self.write_inner(s).map_err(Error::io(self.what.clone()))
    }

    fn write_inner(&mut self, s: &StateV3) -> std::io::Result<()> {
        let with_truth = match self.with_truth {
            Some(t) => t,
            None => {
                let t = s.has_ground_truth;
                writeln!(self.out, "{}", header(t))?;
                self.with_truth = Some(t);
                t
            }
        };
        let o = &mut self.out;
        if s.time_s.is_finite() {
            write!(o, "{}", s.time_s)?;
        } else {
            o.write_all(b"nan")?;
        }
        write!(
            o,
            ",{},{},{},{},{},{},{},{}",
            s.seq,
            s.robot_state,
            s.task_id,
            s.task_phase,
            s.task_outcome,
            s.fault_code,
            s.mode,
            s.phase_switches
        )?;
        num(o, s.alpha)?;
        num(o, s.f_hat)?;
        for v in &s.f_ext_hat_o[..3] {
            num(o, *v)?;
        }
        num(o, s.k_t)?;
        num(o, s.d_t)?;
        num(o, s.z_c_latched)?;
        for v in s.o_p_tcp.iter().chain(&s.o_v_tcp) {
            num(o, *v)?;
        }
        for v in &s.task_direction_o {
            num(o, *v)?;
        }
        num(o, s.axis_position())?;
        if with_truth {
            let t = if s.has_ground_truth {
                s.f_ext_true_o
            } else {
                [f64::NAN; 6]
            };
            for v in &t[..3] {
                num(o, *v)?;
            }
            num(o, s.true_axis_force().unwrap_or(f64::NAN))?;
        }
        for v in s.q.iter().chain(&s.dq).chain(&s.tau_cmd) {
            num(o, *v)?;
        }
        writeln!(
            o,
            ",{},{},{},{},{}",
            s.lease_holder_id,
            s.cycles,
            s.missed_deadlines,
            s.last_compute_ns,
            s.last_wake_latency_ns
        )?;
        self.rows += 1;
        Ok(())
    }

    /// Flushes and returns the inner writer.
    pub fn finish(self) -> Result<W, Error> {
        let what = self.what;
        self.out.into_inner().map_err(|e| Error::Io {
            what,
            source: e.into_error(),
        })
    }

    /// Flushes the buffer.
    pub fn flush(&mut self) -> Result<(), Error> {
        self.out.flush().map_err(Error::io(self.what.clone()))
    }
}

/// Where [`record`] writes samples: [`CsvWriter`] or [`McapWriter`](crate::mcap::McapWriter).
pub trait StateSink {
    /// Appends one sample.
    fn write_state(&mut self, s: &StateV3) -> Result<(), Error>;
    /// Samples written.
    fn rows(&self) -> u64;
    /// Pushes what was written to the file.
    fn flush(&mut self) -> Result<(), Error>;
}

impl<W: Write> StateSink for CsvWriter<W> {
    fn write_state(&mut self, s: &StateV3) -> Result<(), Error> {
        CsvWriter::write_state(self, s)
    }

    fn rows(&self) -> u64 {
        CsvWriter::rows(self)
    }

    fn flush(&mut self) -> Result<(), Error> {
        CsvWriter::flush(self)
    }
}

/// When a recording stops (whichever comes first; neither = until Ctrl-C).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RecordLimits {
    /// Daemon time from the first sample, s: a sample at or after it is not written.
    pub seconds: Option<f64>,
    /// Number of rows.
    pub samples: Option<u64>,
}

/// Why a recording ended normally.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordEnd {
    /// `seconds` of daemon time were recorded.
    Seconds,
    /// `samples` rows were written.
    Samples,
    /// Ctrl-C / SIGTERM.
    Interrupted,
}

/// What a recording got.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordSummary {
    /// Rows written.
    pub rows: u64,
    /// Gaps in `seq` (runs of samples overwritten before this client read them).
    pub gaps: u64,
    /// Samples lost in those gaps.
    pub lost: u64,
    /// Daemon time covered, s.
    pub duration_s: f64,
    /// Why it ended.
    pub end: RecordEnd,
}

/// Records every sample of `stream` to `csv` (a CSV or an MCAP writer) until a limit, Ctrl-C,
/// or an error (the file is flushed in every case). `on_sample` sees each written sample (after it was written).
/// Errors: `DaemonLost` (no sample for 1 s), `DaemonRestarted`, I/O.
pub fn record<S: StateSink>(
    client: &mut Client,
    stream: &mut StateStream,
    csv: &mut S,
    limits: RecordLimits,
    mut on_sample: impl FnMut(&StateV3),
) -> Result<RecordSummary, Error> {
    let mut t0: Option<f64> = None;
    let mut last_t = 0.0;
    let mut instance: Option<u64> = None;
    let gaps0 = stream.gaps();
    let lost0 = stream.lost();
    let result = (|| loop {
        // A bounded batch (as `StateStream::drain`): a recorder slower than the daemon still
        // gets to its liveness and Ctrl-C checks.
        let batch = Instant::now();
        while batch.elapsed() < DRAIN_BUDGET
            && let Some(s) = stream.try_next()?
        {
            if let Some(id) = instance
                && id != s.daemon_instance_id
            {
                return Err(Error::DaemonRestarted {
                    old: id,
                    new: s.daemon_instance_id,
                });
            }
            instance = Some(s.daemon_instance_id);
            let start = *t0.get_or_insert(s.time_s);
            if limits.seconds.is_some_and(|l| s.time_s - start >= l) {
                return Ok(RecordEnd::Seconds);
            }
            csv.write_state(&s)?;
            last_t = s.time_s;
            on_sample(&s);
            if limits.samples.is_some_and(|n| csv.rows() >= n) {
                return Ok(RecordEnd::Samples);
            }
        }
        stream.check_alive()?;
        client.sleep(POLL_INTERVAL);
        if client.interrupted() {
            return Ok(RecordEnd::Interrupted);
        }
    })();
    csv.flush()?;
    let end = result?;
    Ok(RecordSummary {
        rows: csv.rows(),
        gaps: stream.gaps() - gaps0,
        lost: stream.lost() - lost0,
        duration_s: t0.map_or(0.0, |t| last_t - t),
        end,
    })
}

/// One CSV row as the plots and metrics need it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Daemon time, s.
    pub time_s: f64,
    /// `seq`.
    pub seq: u64,
    /// `task_phase` code.
    pub task_phase: u32,
    /// `task_outcome` code.
    pub task_outcome: u32,
    /// `mode` code.
    pub mode: u32,
    /// `phase_switches`.
    pub phase_switches: u32,
    /// α.
    pub alpha: f64,
    /// f̂, N.
    pub f_hat: f64,
    /// True contact force along the task axis (`f_true_axis_n`; `f_true_z_n` in older files), N,
    /// when the file has ground truth.
    pub f_true: Option<f64>,
    /// K_t, N/m.
    pub k_t: f64,
    /// TCP position along the task axis (`axis_pos_m`, [`StateV3::axis_position`]; `tcp_z_m` in older
    /// files), m.
    pub tcp_z: f64,
}

/// The rows of a CSV written by [`CsvWriter`] (columns found by name, so column order and
/// extra columns do not matter; `f_true_z_n` is optional).
pub fn read_rows(path: &Path) -> Result<Vec<Row>, Error> {
    let shown = path.display().to_string();
    let file = std::fs::File::open(path).map_err(Error::io(format!("read {shown}")))?;
    read_rows_from(BufReader::new(file), &shown)
}

/// As [`read_rows`], from any reader; `name` names it in errors.
pub fn read_rows_from(reader: impl BufRead, name: &str) -> Result<Vec<Row>, Error> {
    let err = |line: usize, msg: String| Error::Csv {
        path: name.to_owned(),
        line,
        msg,
    };
    let mut lines = reader.lines();
    let head = match lines.next() {
        Some(h) => h.map_err(Error::io(format!("read {name}")))?,
        None => return Err(err(1, "empty file (no header)".into())),
    };
    let cols: Vec<&str> = head.trim().split(',').collect();
    let find = |c: &str| cols.iter().position(|h| *h == c);
    let need = |c: &str| find(c).ok_or_else(|| err(1, format!("no column {c}")));
    let i_time = need("time_s")?;
    let i_seq = need("seq")?;
    let i_phase = need("task_phase")?;
    let i_outcome = need("task_outcome")?;
    let i_mode = need("mode")?;
    let i_sw = need("phase_switches")?;
    let i_alpha = need("alpha")?;
    let i_fhat = need("f_hat_n")?;
    let i_kt = need("k_t_n_per_m")?;
    // Along the task axis; files written before the direction existed have z only (the same
    // for the default direction).
    let i_z = find("axis_pos_m").map_or_else(|| need("tcp_z_m"), Ok)?;
    let i_true = find("f_true_axis_n").or_else(|| find("f_true_z_n"));
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        let line_no = n + 2;
        let line = line.map_err(Error::io(format!("read {name}")))?;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.trim().split(',').collect();
        if cells.len() != cols.len() {
            return Err(err(
                line_no,
                format!("{} cells, the header has {}", cells.len(), cols.len()),
            ));
        }
        let f = |i: usize| -> Result<f64, Error> {
            cells[i]
                .parse::<f64>()
                .map_err(|e| err(line_no, format!("{}: {e}", cols[i])))
        };
        let u = |i: usize| -> Result<u64, Error> {
            cells[i]
                .parse::<u64>()
                .map_err(|e| err(line_no, format!("{}: {e}", cols[i])))
        };
        let code = |i: usize| -> Result<u32, Error> {
            u32::try_from(u(i)?).map_err(|e| err(line_no, format!("{}: {e}", cols[i])))
        };
        rows.push(Row {
            time_s: f(i_time)?,
            seq: u(i_seq)?,
            task_phase: code(i_phase)?,
            task_outcome: code(i_outcome)?,
            mode: code(i_mode)?,
            phase_switches: code(i_sw)?,
            alpha: f(i_alpha)?,
            f_hat: f(i_fhat)?,
            f_true: match i_true {
                Some(i) => Some(f(i)?).filter(|v| v.is_finite()),
                None => None,
            },
            k_t: f(i_kt)?,
            tcp_z: f(i_z)?,
        });
    }
    Ok(rows)
}

/// Converts a state to the [`Row`] a recorder would read back.
#[must_use]
pub fn row_of(s: &StateV3) -> Row {
    Row {
        time_s: s.time_s,
        seq: s.seq,
        task_phase: s.task_phase,
        task_outcome: s.task_outcome,
        mode: s.mode,
        phase_switches: s.phase_switches,
        alpha: s.alpha,
        f_hat: s.f_hat,
        f_true: s.true_axis_force(),
        k_t: s.k_t,
        tcp_z: s.axis_position(),
    }
}
