//! Recording state samples to MCAP, for Foxglove and PlotJuggler: one channel [`TOPIC`] with
//! `json` messages described by a JSON Schema ([`SCHEMA_NAME`], encoding `jsonschema`), which
//! both tools read; chunks compressed with zstd. Message times (log and publish) are the
//! daemon's time `time_s` in ns, as the CSV's first column: in lockstep simulation that runs
//! faster than the wall clock, and plots line up with the daemon's own account.

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use osif_msgs::{RobotStateCode, StateV3, TaskPhaseCode, WIRE_VERSION};
use serde_json::{Value, json};

use crate::csv::StateSink;
use crate::error::Error;

/// The channel's topic.
pub const TOPIC: &str = "/osif/state";
/// The schema's name (the wire type the messages carry, as JSON).
pub const SCHEMA_NAME: &str = "osif.StateV3";

/// A JSON Schema fragment for a number array of length `n`.
fn array(n: usize, description: &str) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n, "description": description})
}

fn num(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn int(description: &str) -> Value {
    json!({"type": "integer", "description": description})
}

/// The JSON Schema of the messages: every property [`message`] writes, with units.
#[must_use]
pub fn schema() -> Value {
    json!({
        "title": SCHEMA_NAME,
        "description": format!("osifd's state (osif-msgs StateV3, wire version {WIRE_VERSION}), one message per 1 ms control cycle. SI units; O is the robot base frame; wrenches are [fx, fy, fz, mx, my, mz] the environment exerts on the robot at the TCP, in O."),
        "type": "object",
        "properties": {
            "time_s": num("daemon time of the cycle, s"),
            "seq": int("sample sequence number (a gap: samples the recorder missed)"),
            "robot_state": int("robot state code (osif-msgs RobotStateCode)"),
            "robot_state_name": {"type": "string", "description": "robot state, kebab-case"},
            "task_id": int("task code (0 none, 1 probe, 2 assemble)"),
            "task_phase": int("task phase code (osif-msgs TaskPhaseCode)"),
            "task_phase_name": {"type": "string", "description": "task phase, kebab-case"},
            "task_outcome": int("task outcome code (0 running, 1 completed, >= 101 aborted)"),
            "fault_code": int("latched safety fault code, 0 none"),
            "mode": int("0 impact (approach) control, 1 force control"),
            "phase_switches": int("impact/force switches in the current task"),
            "alpha": num("fuzzy switching variable alpha in [0, 1]"),
            "f_hat": num("estimated contact force along the task axis, N (>= 0 pressing)"),
            "k_t": num("task-axis impedance stiffness K_t, N/m"),
            "d_t": num("task-axis impedance damping D_t, N s/m"),
            "z_c": {"type": ["number", "null"], "description": "latched surface height z_c in O, m; null when not latched"},
            "o_p_tcp": array(3, "TCP position in O, m"),
            "o_q_tcp": array(4, "TCP orientation in O, quaternion [x, y, z, w]"),
            "o_v_tcp": array(3, "TCP linear velocity in O, m/s"),
            "o_omega_tcp": array(3, "TCP angular velocity in O, rad/s"),
            "f_ext_hat_o": array(6, "estimated external wrench (tared), N and N m"),
            "f_tare_o": array(6, "tare wrench subtracted from the estimate, N and N m"),
            "f_ext_true_o": {"type": ["array", "null"], "items": {"type": "number"}, "minItems": 6, "maxItems": 6, "description": "ground-truth wrench (simulation only), N and N m; null without one"},
            "q": array(7, "joint positions, rad"),
            "dq": array(7, "joint velocities, rad/s"),
            "tau_cmd": array(7, "commanded joint torques after the safety guard, N m"),
            "lease_held": {"type": "boolean", "description": "whether a client holds the lease"},
            "cycles": int("control cycles since the daemon started"),
            "missed_deadlines": int("cycles that missed their deadline since the daemon started"),
            "last_compute_ns": int("compute time of the previous cycle, ns"),
            "last_wake_latency_ns": int("wake-up latency of this cycle, ns"),
            "setpoints_applied": int("setpoint samples applied since the daemon started"),
            "setpoints_refused": int("setpoint samples refused since the daemon started"),
        },
    })
}

/// A finite number, or null (JSON has no NaN).
fn finite(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

fn finite_all(v: &[f64]) -> Value {
    Value::Array(v.iter().map(|x| finite(*x)).collect())
}

/// One sample as the JSON message [`schema`] describes.
#[must_use]
pub fn message(s: &StateV3) -> Value {
    let name = |n: Option<&'static str>| n.unwrap_or("unknown");
    json!({
        "time_s": finite(s.time_s),
        "seq": s.seq,
        "robot_state": s.robot_state,
        "robot_state_name": name(RobotStateCode::from_u32(s.robot_state).map(RobotStateCode::as_str)),
        "task_id": s.task_id,
        "task_phase": s.task_phase,
        "task_phase_name": name(TaskPhaseCode::from_u32(s.task_phase).map(TaskPhaseCode::as_str)),
        "task_outcome": s.task_outcome,
        "fault_code": s.fault_code,
        "mode": s.mode,
        "phase_switches": s.phase_switches,
        "alpha": finite(s.alpha),
        "f_hat": finite(s.f_hat),
        "k_t": finite(s.k_t),
        "d_t": finite(s.d_t),
        "z_c": s.z_c_latched().map_or(Value::Null, finite),
        "o_p_tcp": finite_all(&s.o_p_tcp),
        "o_q_tcp": finite_all(&s.o_q_tcp),
        "o_v_tcp": finite_all(&s.o_v_tcp),
        "o_omega_tcp": finite_all(&s.o_omega_tcp),
        "f_ext_hat_o": finite_all(&s.f_ext_hat_o),
        "f_tare_o": finite_all(&s.f_tare_o),
        "f_ext_true_o": s.ground_truth().map_or(Value::Null, |t| finite_all(&t)),
        "q": finite_all(&s.q),
        "dq": finite_all(&s.dq),
        "tau_cmd": finite_all(&s.tau_cmd),
        "lease_held": s.lease_holder_id != 0,
        "cycles": s.cycles,
        "missed_deadlines": s.missed_deadlines,
        "last_compute_ns": s.last_compute_ns,
        "last_wake_latency_ns": s.last_wake_latency_ns,
        "setpoints_applied": s.setpoints_applied,
        "setpoints_refused": s.setpoints_refused,
    })
}

/// Writes state samples to an MCAP file (call [`McapWriter::finish`] to write its summary and
/// index; a file not finished is still readable by streaming readers up to its last chunk).
pub struct McapWriter<W: Write + Seek> {
    inner: mcap::Writer<W>,
    channel: u16,
    rows: u64,
    buf: Vec<u8>,
    what: String,
}

impl<W: Write + Seek> std::fmt::Debug for McapWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapWriter")
            .field("what", &self.what)
            .field("rows", &self.rows)
            .finish_non_exhaustive()
    }
}

fn mcap_err(what: &str) -> impl Fn(mcap::McapError) -> Error + '_ {
    move |e| Error::Io {
        what: what.to_owned(),
        source: std::io::Error::other(e.to_string()),
    }
}

impl McapWriter<BufWriter<std::fs::File>> {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> Result<Self, Error> {
        let what = format!("write {}", path.display());
        let file = std::fs::File::create(path).map_err(Error::io(what.clone()))?;
        Self::new(BufWriter::with_capacity(1 << 16, file), what)
    }
}

impl<W: Write + Seek> McapWriter<W> {
    /// Writes to `inner` (the header, the schema and the channel at once); `what` names it in
    /// errors.
    pub fn new(inner: W, what: impl Into<String>) -> Result<Self, Error> {
        let what = what.into();
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("osif-client ", env!("CARGO_PKG_VERSION")));
        let mut inner = options.create(inner).map_err(mcap_err(&what))?;
        let schema = serde_json::to_vec(&schema()).map_err(|e| Error::Io {
            what: what.clone(),
            source: e.into(),
        })?;
        let schema_id = inner
            .add_schema(SCHEMA_NAME, "jsonschema", &schema)
            .map_err(mcap_err(&what))?;
        let metadata = BTreeMap::from([("wire_version".to_owned(), WIRE_VERSION.to_string())]);
        let channel = inner
            .add_channel(schema_id, TOPIC, "json", &metadata)
            .map_err(mcap_err(&what))?;
        Ok(Self {
            inner,
            channel,
            rows: 0,
            buf: Vec::with_capacity(2048),
            what,
        })
    }

    /// Writes the summary and the index, and returns the inner writer (flushed for a
    /// `BufWriter` with [`Write::flush`]).
    pub fn finish(mut self) -> Result<W, Error> {
        self.inner.finish().map_err(mcap_err(&self.what))?;
        let mut inner = self.inner.into_inner();
        inner.flush().map_err(Error::io(self.what.clone()))?;
        Ok(inner)
    }
}

impl<W: Write + Seek> StateSink for McapWriter<W> {
    fn write_state(&mut self, s: &StateV3) -> Result<(), Error> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &message(s)).map_err(|e| Error::Io {
            what: self.what.clone(),
            source: e.into(),
        })?;
        let t_ns = if s.time_s.is_finite() && s.time_s > 0.0 {
            // Daemon time, ns (u64 holds 584 years of it).
            (s.time_s * 1e9).round() as u64
        } else {
            0
        };
        let header = mcap::records::MessageHeader {
            channel_id: self.channel,
            // MCAP's sequence is 32 bits; `seq` wraps after 49 days at 1 kHz.
            sequence: s.seq as u32,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.inner
            .write_to_known_channel(&header, &self.buf)
            .map_err(mcap_err(&self.what))?;
        self.rows += 1;
        Ok(())
    }

    fn rows(&self) -> u64 {
        self.rows
    }

    fn flush(&mut self) -> Result<(), Error> {
        // Closing the chunk puts every written message into the file.
        self.inner.flush().map_err(mcap_err(&self.what))
    }
}
