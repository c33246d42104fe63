//! `osif`: the command-line client of osifd.

mod builtin_cmd;
mod daemon_proc;
mod payload_cmd;
mod scan_cmd;

use std::ffi::OsString;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Args, Parser, Subcommand};
use daemon_proc::{DaemonChild, default_osifd_path};
use iceoryx2::prelude::{LogLevel, set_log_level};
use osif_client::csv::{
    CsvWriter, RecordEnd, RecordLimits, RecordSummary, read_rows, record, row_of,
};
use osif_client::error::fault_text;
use osif_client::mcap::McapWriter;
use osif_client::metrics::{TaskMetrics, task_metrics};
use osif_client::{Client, Error, Progress, TaskRequest, TaskSummary, exit, run_task};
use osif_control::task::TaskKind;
use osif_lab as experiment;
use osif_lab::plot::{PlotRefs, plot_svg};
use osif_msgs::{
    FaultKind, ModeCode, RobotStateCode, StateV3, TaskId, TaskOutcomeCode, TaskParamsV2,
    TaskPhaseCode,
};

const EXIT_CODES: &str = "\
Exit codes:
  0    completed (probe/assemble: outcome completed; other commands: done)
  1    other error (I/O, malformed CSV, plot, IPC failure)
  2    usage error
  3    refused by the daemon (the reason and the field are printed)
  4    task aborted (the reason is printed, e.g. \"no contact within max travel\")
  5    fault (the latched fault is printed)
  6    timeout: the client waited longer than the task's timeout + 5 s (daemon time)
  7    no daemon (service absent, no server, no reply within 500 ms; demo: osifd could not start)
  8    daemon restarted (instance id changed) or lost (no state for 1 s, no reply to a lease
       renewal, lease dropped)
  130  interrupted (Ctrl-C / SIGTERM: the task was stopped and the lease released)

Every duration the client reports is daemon time (StateV3::time_s), which in lockstep
simulation runs faster than the wall clock.";

/// The osif command-line client: run probes and assemblies on osifd, watch, record and plot.
#[derive(Debug, Parser)]
#[command(name = "osif", version, about, after_help = EXIT_CODES)]
struct Cli {
    /// Prefix in front of every iceoryx2 service name (tests and parallel daemons only).
    #[arg(long, global = true, default_value = "", hide = true)]
    service_prefix: String,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Clone, Args)]
struct TaskArgs {
    /// Impact force limit f_imp_max, N.
    #[arg(long = "f-imp", default_value_t = 10.0)]
    f_imp: f64,
    /// Force-control reference f_ref, N.
    #[arg(long = "f-ref", default_value_t = 30.0)]
    f_ref: f64,
    /// Hold time at f_ref after the force settled, s.
    #[arg(long, default_value_t = 2.0)]
    hold: f64,
    /// Travel without contact before aborting, m.
    #[arg(long = "max-travel", default_value_t = 0.1)]
    max_travel: f64,
    /// Time limit of the whole task, s (daemon time).
    #[arg(long, default_value_t = 60.0)]
    timeout: f64,
    /// Approach direction: a unit vector X,Y,Z in the base frame (e.g. -1,0,0 towards a wall
    /// at -x), or `tool` for the TCP's z axis at the start. The force is controlled along it;
    /// the other translations and the orientation are held compliantly.
    #[arg(long, default_value = "0,0,-1", value_parser = parse_direction, allow_hyphen_values = true)]
    direction: TaskDirection,
    /// Free-space clearance along the direction, m: no contact is possible within it, so it is
    /// crossed at the clearance speed ([controller.impact] clear-speed) before the approach.
    #[arg(long, default_value_t = 0.0)]
    clear: f64,
    /// The stiffest surface this task may meet, N/m (e.g. 5e3 for foam, 5e4 for wood through the
    /// arm): the approach speed is chosen so that its impact stays within f_imp. Default: the
    /// daemon's [controller.impact] k-e-max (50 kN/m). A softer value approaches faster, and a
    /// surface stiffer than declared is met harder (as √K_e).
    #[arg(long = "k-e-max", value_parser = parse_stiffness)]
    k_e_max: Option<u32>,
}

/// Parses a stiffness in N/m (a finite number >= 1, e.g. `5000` or `5e3`), rounded to the
/// wire's integer N/m; the daemon checks its range.
fn parse_stiffness(s: &str) -> Result<u32, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number (N/m, e.g. 5000 or 5e3)"))?;
    if !(v.is_finite() && v >= 1.0 && v <= f64::from(u32::MAX)) {
        return Err(format!("{s:?}: give a stiffness in N/m, from 100 to 1e7"));
    }
    Ok(v.round() as u32)
}

/// `--direction`: a base-frame vector or the tool's z axis.
#[derive(Debug, Clone, Copy, PartialEq)]
enum TaskDirection {
    Base([f64; 3]),
    Tool,
}

/// Parses `tool` or `X,Y,Z` (a unit vector within 1e-3; the daemon normalises it).
fn parse_direction(s: &str) -> Result<TaskDirection, String> {
    if s.trim() == "tool" {
        return Ok(TaskDirection::Tool);
    }
    let v = parse_vector::<3>(s)?;
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (n - 1.0).abs() > osif_msgs::UNIT_TOLERANCE {
        return Err(format!(
            "{s:?} has length {n:.4}: give a unit vector (e.g. 0,0,-1 or 0.7071,0,-0.7071) or `tool`"
        ));
    }
    Ok(TaskDirection::Base(v))
}

/// Parses `N` comma-separated finite numbers.
fn parse_vector<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("{s:?}: expected {N} comma-separated numbers"));
    }
    let mut v = [0.0; N];
    for (x, p) in v.iter_mut().zip(&parts) {
        *x = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| format!("{s:?}: {p:?} is not a finite number"))?;
    }
    Ok(v)
}

impl TaskArgs {
    fn params(&self, depth_m: f64) -> TaskParamsV2 {
        let (direction, frame) = match self.direction {
            TaskDirection::Base(d) => (d, osif_msgs::DirectionFrame::Base),
            TaskDirection::Tool => ([0.0, 0.0, 1.0], osif_msgs::DirectionFrame::Tool),
        };
        TaskParamsV2 {
            f_imp_max: self.f_imp,
            f_ref: self.f_ref,
            hold_s: self.hold,
            max_travel_m: self.max_travel,
            timeout_s: self.timeout,
            depth_m,
            direction,
            clear_m: self.clear,
            direction_frame: frame.as_u32(),
            k_e_max_n_per_m: self.k_e_max.unwrap_or(0),
        }
    }
}

/// `osif move`: a joint target or a TCP pose (base frame).
#[derive(Debug, Clone, Args)]
#[command(group(clap::ArgGroup::new("target").required(true).args(["joints", "to"])))]
struct MoveArgs {
    /// Joint target, rad: seven comma-separated numbers.
    #[arg(long, value_parser = parse_vector::<7>, allow_hyphen_values = true)]
    joints: Option<[f64; 7]>,
    /// TCP position target in the base frame, m: X,Y,Z (without --rpy/--quat the orientation
    /// is kept).
    #[arg(long, value_parser = parse_vector::<3>, allow_hyphen_values = true)]
    to: Option<[f64; 3]>,
    /// TCP orientation target as roll, pitch, yaw, rad (R = Rz(yaw) Ry(pitch) Rx(roll)).
    #[arg(long, value_parser = parse_vector::<3>, allow_hyphen_values = true, requires = "to", conflicts_with = "quat")]
    rpy: Option<[f64; 3]>,
    /// TCP orientation target as a unit quaternion X,Y,Z,W.
    #[arg(long, value_parser = parse_unit_quaternion, allow_hyphen_values = true, requires = "to")]
    quat: Option<[f64; 4]>,
    /// Fraction of the configured velocity, acceleration and jerk limits, (0, 1].
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Unexpected-contact threshold, N (0: the daemon's `[motion] contact-force-n`).
    #[arg(long, default_value_t = 0.0)]
    contact_force: f64,
    /// Interpolation: auto (joint space for large motions, Cartesian for short ones, by the
    /// daemon's `[motion]` rule), joint, or cartesian (a straight TCP line).
    #[arg(long, value_enum, default_value_t = MoveInterp::Auto)]
    interpolation: MoveInterp,
    /// Give up after this long (daemon time), s.
    #[arg(long, default_value_t = 60.0)]
    timeout: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum MoveInterp {
    Auto,
    Joint,
    Cartesian,
}

/// Parses X,Y,Z,W as a unit quaternion (within the wire's tolerance).
fn parse_unit_quaternion(s: &str) -> Result<[f64; 4], String> {
    let q = parse_vector::<4>(s)?;
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (n - 1.0).abs() > osif_msgs::UNIT_TOLERANCE {
        return Err(format!(
            "{s:?} has norm {n:.4}: give a unit quaternion X,Y,Z,W"
        ));
    }
    Ok(q)
}

impl MoveArgs {
    fn params(&self) -> osif_msgs::MoveParamsV1 {
        use osif_msgs::{MoveInterpolation, MoveTarget};
        let interpolation = match self.interpolation {
            MoveInterp::Auto => MoveInterpolation::Auto,
            MoveInterp::Joint => MoveInterpolation::Joint,
            MoveInterp::Cartesian => MoveInterpolation::Cartesian,
        };
        let mut m = osif_msgs::MoveParamsV1 {
            velocity_scale: self.speed,
            contact_force_n: self.contact_force,
            interpolation: interpolation.as_u32(),
            ..osif_msgs::MoveParamsV1::zeroed()
        };
        if let Some(q) = self.joints {
            m.q = q;
            m.target = MoveTarget::Joints.as_u32();
            return m;
        }
        // clap requires one of --joints and --to.
        m.o_p = self.to.unwrap_or_default();
        let q = if let Some([r, pi, y]) = self.rpy {
            Some(nalgebra::UnitQuaternion::from_euler_angles(r, pi, y))
        } else if let Some([x, y, z, w]) = self.quat {
            Some(nalgebra::UnitQuaternion::from_quaternion(
                nalgebra::Quaternion::new(w, x, y, z),
            ))
        } else {
            None
        };
        match q {
            Some(q) => {
                m.o_q = [q.i, q.j, q.k, q.w];
                m.target = MoveTarget::Pose.as_u32();
            }
            None => m.target = MoveTarget::Position.as_u32(),
        }
        m
    }
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Move the arm to a joint configuration (--joints) or a TCP pose (--to, with --rpy or
    /// --quat; base frame) along a jerk-limited, time-optimal trajectory; an unexpected contact
    /// stops it and holds.
    Move(MoveArgs),
    /// Probe the surface below the TCP (or along --direction): approach, contact, hold f_ref,
    /// retract. With --at, move to --standoff before the point first and report where the
    /// surface was touched.
    Probe {
        #[command(flatten)]
        task: TaskArgs,
        /// Probe at this point of the surface, base frame X,Y,Z, m: move to `--standoff` before it
        /// along the direction (orientation kept), probe, retract, print the contact point.
        #[arg(long, value_parser = parse_vector::<3>, allow_hyphen_values = true)]
        at: Option<[f64; 3]>,
        /// With --at: the start's distance before the point along the direction, m (below
        /// --max-travel).
        #[arg(long, default_value_t = 0.03, requires = "at")]
        standoff: f64,
        /// With --at: the move's fraction of the configured motion limits, (0, 1].
        #[arg(long, default_value_t = 1.0, requires = "at")]
        speed: f64,
    },
    /// Probe a grid of points and fit a plane: from --origin (the first probe's start, base
    /// frame) over --size in base x and y at --step; each point: move there (orientation
    /// kept), probe along the direction, retract. Writes OUT/scan.csv (the contact points) and
    /// OUT/heightmap.svg, prints a line per point and the fitted plane (height, normal,
    /// residual).
    Scan {
        #[command(flatten)]
        task: TaskArgs,
        /// The first start position, base frame X,Y,Z, m.
        #[arg(long, value_parser = parse_vector::<3>, allow_hyphen_values = true)]
        origin: [f64; 3],
        /// The grid's extent along base x and y, SX,SY, m.
        #[arg(long, value_parser = parse_vector::<2>)]
        size: [f64; 2],
        /// The grid pitch, m.
        #[arg(long)]
        step: f64,
        /// The moves' fraction of the configured motion limits, (0, 1].
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Output directory.
        #[arg(long, default_value = "osif-scan")]
        out: PathBuf,
    },
    /// Insert the carried part onto its shaft: as probe, to a depth below the start.
    Assemble {
        #[command(flatten)]
        task: TaskArgs,
        /// Travel below the start height at which the insertion is complete, m.
        #[arg(long, default_value_t = 0.05)]
        depth: f64,
    },
    /// One snapshot of the daemon: robot state, task, fault, lease, timing.
    Status {
        /// Print the snapshot as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Live view of the state until Ctrl-C (or --seconds of wall time).
    Monitor {
        /// Display rate, Hz.
        #[arg(long, default_value_t = 10.0)]
        hz: f64,
        /// Stop after this many wall-clock seconds.
        #[arg(long)]
        seconds: Option<f64>,
    },
    /// Stop the running task (any client may).
    Stop,
    /// Hold the current pose (any client may).
    Hold,
    /// Clear a latched fault (acquires the lease for the command).
    Recover,
    /// Declare the payload the arm carries at the flange (a point mass; --mass 0 removes it):
    /// the model compensates its weight and the next tare is judged afresh. Not while a task
    /// runs. For a permanent one, set [controller] payload-mass-kg / payload-com-m.
    /// Identify the carried part: move the wrist through 6 orientations from where the arm is,
    /// hold each (--settle), average the estimated wrench (--average), come back, and fit the
    /// mass and the centre of mass. Record the same poses once with the gripper empty
    /// (--record-reference FILE) and pass it (--reference FILE): the sensorless estimate's
    /// model bias is then subtracted pose by pose. --apply sets the result in the daemon's model.
    IdentifyPayload {
        /// Measure the poses with the gripper empty and write them to FILE (JSON), nothing else.
        #[arg(long, conflicts_with_all = ["reference", "apply"])]
        record_reference: Option<PathBuf>,
        /// The empty-gripper measurement of the same poses (from --record-reference).
        #[arg(long)]
        reference: Option<PathBuf>,
        /// Set the identified payload in the daemon's model (as set-payload).
        #[arg(long)]
        apply: bool,
        /// The moves' fraction of the configured motion limits, (0, 1].
        #[arg(long, default_value_t = 0.5)]
        speed: f64,
        /// Settling time at each pose before averaging, s (daemon time).
        #[arg(long, default_value_t = 1.0)]
        settle: f64,
        /// Averaging time at each pose, s (daemon time).
        #[arg(long, default_value_t = 0.5)]
        average: f64,
    },
    SetPayload {
        /// Mass, kg (0 ..= 3).
        #[arg(long)]
        mass: f64,
        /// Centre of mass in the flange frame X,Y,Z, m (each within 0.3 m).
        #[arg(long, default_value = "0,0,0", value_parser = parse_vector::<3>, allow_hyphen_values = true)]
        com: [f64; 3],
    },
    /// Record every state sample to CSV or MCAP (PlotJuggler, Foxglove) until Ctrl-C or a limit.
    #[command(group(clap::ArgGroup::new("format").required(true).args(["csv", "mcap"])))]
    Record {
        /// Output file, CSV.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Output file, MCAP: topic /osif/state, JSON messages with a JSON schema, zstd chunks.
        #[arg(long)]
        mcap: Option<PathBuf>,
        /// Stop after this much daemon time, s.
        #[arg(long)]
        seconds: Option<f64>,
        /// Stop after this many samples.
        #[arg(long)]
        samples: Option<u64>,
    },
    /// Plot a recorded CSV (force, alpha, K_t over time) to SVG.
    Plot {
        /// The CSV written by `osif record` (or `osif demo`).
        file: PathBuf,
        /// Output SVG.
        #[arg(long)]
        out: PathBuf,
        /// Draw the impact force limit at this force, N.
        #[arg(long = "f-imp")]
        f_imp: Option<f64>,
        /// Draw the force reference at this force, N.
        #[arg(long = "f-ref")]
        f_ref: Option<f64>,
    },
    /// Run an experiment in-process on the simulated Panda (lockstep, through osifd's RT
    /// cycle): telemetry CSV, SVG plots, metrics.json; or `paper` / `sweep`.
    Experiment(Box<ExperimentArgs>),
    /// Re-run a recorded experiment from DIR/inputs.json into --out and check that the
    /// telemetry is bit-identical (exit 0 when it is).
    Replay {
        /// The recorded experiment's directory.
        dir: PathBuf,
        /// Output directory of the re-run.
        #[arg(long)]
        out: PathBuf,
    },
    /// Start osifd on the simulated Panda, run a probe and an assembly, record, plot, summarise.
    Demo {
        /// Pace the simulation in real time (`--clock auto`) instead of lockstep.
        #[arg(long)]
        realtime: bool,
        /// Output directory (probe.csv/.svg, assemble.csv/.svg).
        #[arg(long, default_value = "./osif-out")]
        out: PathBuf,
        /// The daemon executable (default: osifd next to this executable).
        #[arg(long)]
        osifd: Option<PathBuf>,
        /// Daemon config file (default: config/osifd.toml when it exists, else the built-in one).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Directory of the scenario files (default: the built-in scenarios).
        #[arg(long)]
        scenarios: Option<PathBuf>,
        /// Lockstep speed passed to osifd (`--speed`: simulated seconds per wall second, 0 = as
        /// fast as possible); default: the daemon's.
        #[arg(long)]
        speed: Option<f64>,
    },
    /// The files built into the binaries (reference configuration, Panda URDF, scenarios):
    /// list them, or print one to copy and edit.
    Builtin {
        #[command(subcommand)]
        cmd: builtin_cmd::BuiltinCmd,
    },
}

fn main() -> ExitCode {
    set_log_level(LogLevel::Error);
    let cli = Cli::parse();
    let code = match run(cli) {
        Ok(code) => code,
        Err(e) => {
            report_error(&e);
            e.exit_code()
        }
    };
    ExitCode::from(u8::try_from(code).unwrap_or(1))
}

fn report_error(e: &Error) {
    eprintln!("osif: {e}");
    if let Some(s) = e.summary() {
        print_summary(s);
    }
}

fn run(cli: Cli) -> Result<i32, Error> {
    let prefix = cli.service_prefix.as_str();
    let connect = || Client::connect_with_prefix(prefix);
    match cli.cmd {
        Cmd::Probe { task, at: None, .. } => {
            run_one(&mut connect()?, TaskRequest::probe(task.params(0.0)))
        }
        Cmd::Probe {
            task,
            at: Some(at),
            standoff,
            speed,
        } => scan_cmd::probe_at(&mut connect()?, task.params(0.0), at, standoff, speed),
        Cmd::Scan {
            task,
            origin,
            size,
            step,
            speed,
            out,
        } => scan_cmd::scan(
            &mut connect()?,
            task.params(0.0),
            osif_client::scan::Grid { origin, size, step },
            speed,
            &out,
        ),
        Cmd::Move(args) => run_move(&mut connect()?, args.params(), args.timeout),
        Cmd::Assemble { task, depth } => {
            run_one(&mut connect()?, TaskRequest::assemble(task.params(depth)))
        }
        Cmd::Status { json } => status(&mut connect()?, json),
        Cmd::Monitor { hz, seconds } => monitor(&mut connect()?, hz, seconds),
        Cmd::Stop => {
            let r = connect()?.stop()?;
            println!("stop accepted (robot {})", robot_state_name(r.robot_state));
            Ok(exit::OK)
        }
        Cmd::Hold => {
            let r = connect()?.hold()?;
            println!("hold accepted (robot {})", robot_state_name(r.robot_state));
            Ok(exit::OK)
        }
        Cmd::Recover => {
            let mut c = connect()?;
            c.acquire_lease()?;
            let result = c.recover();
            let released = c.release_lease();
            let r = result?;
            released?;
            println!("recovered (robot {})", robot_state_name(r.robot_state));
            Ok(exit::OK)
        }
        Cmd::IdentifyPayload {
            record_reference,
            reference,
            apply,
            speed,
            settle,
            average,
        } => {
            if !(settle.is_finite() && settle >= 0.0 && average.is_finite() && average > 0.0) {
                eprintln!("--settle must be >= 0 and --average > 0");
                return Ok(exit::USAGE);
            }
            payload_cmd::identify(
                &mut connect()?,
                record_reference.as_deref(),
                reference.as_deref(),
                apply,
                speed,
                payload_cmd::Timing {
                    settle_s: settle,
                    average_s: average,
                },
            )
        }
        Cmd::SetPayload { mass, com } => {
            let mut c = connect()?;
            c.acquire_lease()?;
            let result = c.set_payload(mass, com);
            let released = c.release_lease();
            result?;
            released?;
            println!(
                "payload set: {mass} kg at ({}, {}, {}) m in the flange frame",
                com[0], com[1], com[2]
            );
            Ok(exit::OK)
        }
        Cmd::Record {
            csv,
            mcap,
            seconds,
            samples,
        } => {
            let limits = RecordLimits { seconds, samples };
            match (csv, mcap) {
                (Some(csv), _) => record_cmd(&mut connect()?, &csv, limits),
                (None, Some(mcap)) => record_mcap_cmd(&mut connect()?, &mcap, limits),
                // clap's required group: one of the two is given.
                (None, None) => Ok(exit::USAGE),
            }
        }
        Cmd::Plot {
            file,
            out,
            f_imp,
            f_ref,
        } => {
            let rows = read_rows(&file)?;
            let title = format!("contact force ({})", file.display());
            plot_svg(&rows, &out, PlotRefs { f_imp, f_ref }, &title)?;
            println!("{} rows plotted to {}", rows.len(), out.display());
            Ok(exit::OK)
        }
        Cmd::Experiment(args) => Ok(experiment_cmd(&args)),
        Cmd::Replay { dir, out } => Ok(replay_cmd(&dir, &out)),
        Cmd::Demo {
            realtime,
            out,
            osifd,
            config,
            scenarios,
            speed,
        } => demo(&DemoArgs {
            realtime,
            out,
            osifd,
            config,
            scenarios,
            speed,
            prefix: prefix.to_owned(),
        }),
        Cmd::Builtin { cmd } => Ok(builtin_cmd::run(&cmd)),
    }
}

fn robot_state_name(code: u32) -> String {
    RobotStateCode::from_u32(code).map_or_else(|| format!("state {code}"), |s| s.to_string())
}

fn phase_name(code: u32) -> String {
    TaskPhaseCode::from_u32(code).map_or_else(|| format!("phase {code}"), |p| p.to_string())
}

fn mode_name(code: u32) -> String {
    ModeCode::from_u32(code).map_or_else(|| format!("mode {code}"), |m| m.to_string())
}

/// The live progress line: rewritten in place at ~10 Hz on a terminal, one line per phase
/// change otherwise.
struct ProgressPrinter {
    tty: bool,
    last_print: Option<Instant>,
    last_phase: Option<u32>,
    dirty: bool,
}

impl ProgressPrinter {
    fn new() -> Self {
        Self {
            tty: std::io::stdout().is_terminal(),
            last_print: None,
            last_phase: None,
            dirty: false,
        }
    }

    fn line(p: &Progress) -> String {
        format!(
            "{:<9} alpha {:5.3}  f_hat {:6.2} N  {:<6}  travel {:6.1} mm  t {:7.3} s  switches {}",
            phase_name(p.phase_code),
            p.alpha,
            p.f_hat,
            p.mode.map_or("?", ModeCode::as_str),
            p.travel_mm,
            p.elapsed_s,
            p.switches
        )
    }

    fn on(&mut self, p: &Progress) {
        if !p.started {
            return;
        }
        let mut out = std::io::stdout().lock();
        if self.tty {
            let due = self
                .last_print
                .is_none_or(|t| t.elapsed() >= Duration::from_millis(100));
            if due || self.last_phase != Some(p.phase_code) {
                let _ = write!(out, "\r{:<100}", Self::line(p));
                let _ = out.flush();
                self.last_print = Some(Instant::now());
                self.dirty = true;
            }
        } else if self.last_phase != Some(p.phase_code) {
            let _ = writeln!(out, "{}", Self::line(p));
        }
        self.last_phase = Some(p.phase_code);
    }

    fn finish(&mut self) {
        if self.dirty {
            println!();
            self.dirty = false;
        }
    }
}

fn print_summary(s: &TaskSummary) {
    let outcome = s.outcome.map_or_else(
        || format!("unknown outcome {}", s.outcome_code),
        |o| format!("{} ({})", o.as_str(), o.describe()),
    );
    println!("task       {}", s.task);
    println!("outcome    {outcome}");
    if s.fault_code != 0 {
        println!("fault      {}", fault_text(s.fault_code));
    }
    println!("peak f_hat {:.2} N", s.peak_f_hat);
    println!("final f_hat {:.2} N", s.final_f_hat);
    println!("switches   {}", s.switches);
    println!(
        "duration   {:.3} s (daemon time), max travel {:.1} mm",
        s.duration_s, s.max_travel_mm
    );
    println!(
        "samples    {} seen, {} gaps ({} lost), {} lease renewals, lease {}",
        s.samples,
        s.gaps,
        s.lost,
        s.renewals,
        if s.lease_released {
            "released"
        } else {
            "not released"
        }
    );
}

fn run_task_printing(
    client: &mut Client,
    request: &TaskRequest,
    mut also: impl FnMut(&StateV3, &Progress) -> Result<(), Error>,
) -> Result<TaskSummary, Error> {
    let mut printer = ProgressPrinter::new();
    let result = run_task(client, request, |s, p| {
        printer.on(p);
        also(s, p)
    });
    printer.finish();
    result
}

fn run_one(client: &mut Client, request: TaskRequest) -> Result<i32, Error> {
    // The task's samples, for its contact metrics (from ground truth when the HAL has it, the
    // simulator; on a robot only the estimated final error is known).
    let mut rows = Vec::new();
    let summary = run_task_printing(client, &request, |s, p| {
        if p.started {
            rows.push(row_of(s));
        }
        Ok(())
    })?;
    print_summary(&summary);
    if !rows.is_empty() {
        let m = task_metrics(&rows, request.params.f_imp_max, request.params.f_ref);
        print_task_metrics(&m, request.params.f_imp_max);
    }
    Ok(exit::OK)
}

/// `osif move`: runs the move with a progress line, then the summary: duration, the final
/// error against the target, peak speeds and force.
fn run_move(client: &mut Client, m: osif_msgs::MoveParamsV1, timeout: f64) -> Result<i32, Error> {
    let mut last: Option<StateV3> = None;
    let (mut peak_v, mut peak_w) = (0.0f64, 0.0f64);
    let mut last_print = -1.0;
    // Daemon time of the first and last samples on the trajectory (after the tare).
    let mut on_path: Option<(f64, f64)> = None;
    let request = TaskRequest::moving(m, timeout);
    let result = run_task(client, &request, |s, p| {
        if p.started {
            let v = s.o_v_tcp.iter().map(|x| x * x).sum::<f64>().sqrt();
            let w = s.o_omega_tcp.iter().map(|x| x * x).sum::<f64>().sqrt();
            peak_v = peak_v.max(v);
            peak_w = peak_w.max(w);
            let phase = TaskPhaseCode::from_u32(s.task_phase);
            if matches!(phase, Some(TaskPhaseCode::Moving | TaskPhaseCode::Stopping)) {
                let t0 = on_path.map_or(s.time_s, |(t0, _)| t0);
                on_path = Some((t0, s.time_s));
            }
            if p.elapsed_s - last_print >= 0.1 {
                last_print = p.elapsed_s;
                eprint!(
                    "\rmove {:>8} {:>5.1} %  v {:.3} m/s  f {:.1} N  t {:.2} s   ",
                    phase_name(s.task_phase),
                    if s.motion_progress.is_finite() {
                        s.motion_progress * 100.0
                    } else {
                        0.0
                    },
                    v,
                    s.f_ext_hat_o[..3].iter().map(|x| x * x).sum::<f64>().sqrt(),
                    p.elapsed_s
                );
            }
            last = Some(*s);
        }
        Ok(())
    });
    eprintln!();
    let print = |summary: &TaskSummary| {
        print_summary(summary);
        if let Some(s) = &last {
            print_move_errors(&m, s);
        }
        if let Some((t0, t1)) = on_path {
            println!("trajectory {:.3} s (after the tare)", t1 - t0 + 0.001);
        }
        println!("peak speed {peak_v:.3} m/s, {peak_w:.3} rad/s");
    };
    match result {
        Ok(summary) => {
            print(&summary);
            Ok(exit::OK)
        }
        Err(e) => {
            if let Some(s) = e.summary() {
                print(s);
            }
            if let Error::Refused {
                reason: osif_msgs::RefusalReason::Unreachable,
                ..
            } = &e
            {
                eprintln!(
                    "osif: osifd's log says why (which joint and how far beyond its limit, the \
                     inverse kinematics' residual, or where the straight line leaves the workspace)"
                );
            }
            Err(e)
        }
    }
}

fn print_move_errors(m: &osif_msgs::MoveParamsV1, s: &StateV3) {
    use osif_msgs::MoveTarget;
    let p = nalgebra::Vector3::from(s.o_p_tcp);
    println!("final TCP  {:.4}, {:.4}, {:.4} m", p.x, p.y, p.z);
    match m.target() {
        Some(MoveTarget::Joints) => {
            let e =
                s.q.iter()
                    .zip(&m.q)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0f64, f64::max);
            println!("error      {:.5} rad (largest joint)", e);
        }
        Some(t) => {
            let dp = (p - nalgebra::Vector3::from(m.o_p)).norm();
            if t == MoveTarget::Pose {
                let [x, y, z, w] = s.o_q_tcp;
                let a = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    w, x, y, z,
                ));
                let [x, y, z, w] = m.o_q;
                let b = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    w, x, y, z,
                ));
                println!("error      {:.2} mm, {:.4} rad", dp * 1e3, a.angle_to(&b));
            } else {
                println!("error      {:.2} mm", dp * 1e3);
            }
        }
        None => {}
    }
}

fn status(client: &mut Client, json: bool) -> Result<i32, Error> {
    let (reply, s) = client.snapshot()?;
    let task = TaskId::from_u32(s.task_id)
        .map_or_else(|| format!("task {}", s.task_id), |t| t.to_string());
    let outcome = TaskOutcomeCode::from_u32(s.task_outcome)
        .map_or_else(|| format!("outcome {}", s.task_outcome), |o| o.to_string());
    let fault = match FaultKind::from_u32(s.fault_code) {
        Some(FaultKind::None) => "none".to_owned(),
        Some(k) => format!("{k}: {}", k.describe()),
        None => format!("unknown fault code {}", s.fault_code),
    };
    if json {
        let v = serde_json::json!({
            "daemon_instance_id": format!("{:#018x}", s.daemon_instance_id),
            "wire_version": s.wire_version,
            "robot_state": robot_state_name(s.robot_state),
            "task": task,
            "task_phase": phase_name(s.task_phase),
            "task_outcome": outcome,
            "fault_code": s.fault_code,
            "fault": fault,
            "mode": mode_name(s.mode),
            "lease_holder_id": s.lease_holder(),
            "time_s": s.time_s,
            "cycles": s.cycles,
            "missed_deadlines": s.missed_deadlines,
            "longest_miss_run": s.longest_miss_run,
            "last_compute_ns": s.last_compute_ns,
            "max_compute_ns": s.max_compute_ns,
            "last_wake_latency_ns": s.last_wake_latency_ns,
            "sdre_fallbacks": s.sdre_fallbacks,
            "f_hat_n": s.f_hat,
            "alpha": s.alpha,
            "o_p_tcp_m": s.o_p_tcp,
            "robot_mode": osif_msgs::robot_mode_name(s.robot_mode),
            "fci_version": (s.fci_version != 0).then_some(s.fci_version),
            "command_success_rate": (s.robot_mode != 0)
                .then_some(f64::from(s.command_success_pct) / 100.0),
            "robot_fault": osif_msgs::robot_fault_name(s.robot_fault),
            "setpoints": {
                "received": s.setpoints_received,
                "applied": s.setpoints_applied,
                "refused": s.setpoints_refused,
                "last_refusal": s.last_setpoint_refusal().map(|(r, f)| serde_json::json!({
                    "reason": r.as_str(),
                    "field": f.as_str(),
                    "seq": s.last_setpoint_refused_seq,
                })),
            },
        });
        println!("{v:#}");
        return Ok(exit::OK);
    }
    println!(
        "daemon      instance {:#018x}, wire version {}, time {:.3} s",
        s.daemon_instance_id, s.wire_version, s.time_s
    );
    println!(
        "robot       {} (reply: {})",
        robot_state_name(s.robot_state),
        robot_state_name(reply.robot_state)
    );
    println!(
        "task        {task}, phase {}, outcome {outcome}, mode {}",
        phase_name(s.task_phase),
        mode_name(s.mode)
    );
    match osif_msgs::robot_fault_name(s.robot_fault) {
        Some(why) => println!("fault       {fault} ({why})"),
        None => println!("fault       {fault}"),
    }
    if let Some(mode) = osif_msgs::robot_mode_name(s.robot_mode) {
        println!(
            "arm         mode {mode}, FCI version {}, command success rate {:.2}",
            s.fci_version,
            f64::from(s.command_success_pct) / 100.0
        );
    }
    match s.lease_holder() {
        Some(id) => println!("lease       held by client {id:#018x}"),
        None => println!("lease       free"),
    }
    println!(
        "cycles      {}, missed deadlines {} (longest run {}), SDRE fallbacks {}",
        s.cycles, s.missed_deadlines, s.longest_miss_run, s.sdre_fallbacks
    );
    let last_refusal = s.last_setpoint_refusal().map_or(String::new(), |(r, f)| {
        format!(
            "; last refused: seq {} {r}{}",
            s.last_setpoint_refused_seq,
            if f == osif_msgs::FieldId::None {
                String::new()
            } else {
                format!(" ({f})")
            }
        )
    });
    println!(
        "setpoints   received {}, applied {}, refused {}{last_refusal}",
        s.setpoints_received, s.setpoints_applied, s.setpoints_refused
    );
    println!(
        "latency     compute {:.1} us (max {:.1} us), wake {:.1} us",
        f64::from(s.last_compute_ns) * 1e-3,
        f64::from(s.max_compute_ns) * 1e-3,
        f64::from(s.last_wake_latency_ns) * 1e-3
    );
    println!(
        "contact     f_hat {:.2} N, alpha {:.3}, TCP ({:.4}, {:.4}, {:.4}) m",
        s.f_hat, s.alpha, s.o_p_tcp[0], s.o_p_tcp[1], s.o_p_tcp[2]
    );
    Ok(exit::OK)
}

fn monitor(client: &mut Client, hz: f64, seconds: Option<f64>) -> Result<i32, Error> {
    let period = Duration::from_secs_f64(1.0 / hz.clamp(0.1, 100.0));
    let tty = std::io::stdout().is_terminal();
    let mut stream = client.state_stream()?;
    let first = stream.wait_for_sample(client, osif_client::STATE_SILENCE_LIMIT)?;
    let instance = first.daemon_instance_id;
    let mut latest = first;
    let start = Instant::now();
    let mut next = Instant::now();
    let mut out = std::io::stdout();
    loop {
        stream.drain(|s| {
            latest = *s;
            Ok(())
        })?;
        if latest.daemon_instance_id != instance {
            return Err(Error::DaemonRestarted {
                old: instance,
                new: latest.daemon_instance_id,
            });
        }
        stream.check_alive()?;
        if Instant::now() >= next {
            let s = &latest;
            let line = format!(
                "t {:9.3} s  {:<8} {:<9} {:<9} alpha {:5.3}  f_hat {:6.2} N  {:<6}  K_t {:7.1}  z {:.4} m  missed {}",
                s.time_s,
                robot_state_name(s.robot_state),
                TaskId::from_u32(s.task_id).map_or("?", TaskId::as_str),
                phase_name(s.task_phase),
                s.alpha,
                s.f_hat,
                mode_name(s.mode),
                s.k_t,
                s.o_p_tcp[2],
                s.missed_deadlines
            );
            if tty {
                let _ = write!(out, "\r{line:<120}");
                let _ = out.flush();
            } else {
                let _ = writeln!(out, "{line}");
            }
            next += period;
        }
        if seconds.is_some_and(|l| start.elapsed().as_secs_f64() >= l) {
            break;
        }
        client.sleep(osif_client::POLL_INTERVAL);
        if client.interrupted() {
            break;
        }
    }
    if tty {
        println!();
    }
    Ok(exit::OK)
}

fn record_cmd(client: &mut Client, path: &Path, limits: RecordLimits) -> Result<i32, Error> {
    let mut stream = client.state_stream()?;
    let mut csv = CsvWriter::create(path)?;
    let summary = record(client, &mut stream, &mut csv, limits, |_| {})?;
    csv.finish()?;
    print_record_summary(&summary, path);
    Ok(exit::OK)
}

fn record_mcap_cmd(client: &mut Client, path: &Path, limits: RecordLimits) -> Result<i32, Error> {
    let mut stream = client.state_stream()?;
    let mut file = McapWriter::create(path)?;
    let summary = record(client, &mut stream, &mut file, limits, |_| {})?;
    file.finish()?;
    print_record_summary(&summary, path);
    Ok(exit::OK)
}

fn print_record_summary(summary: &RecordSummary, path: &Path) {
    let end = match summary.end {
        RecordEnd::Seconds => "time limit",
        RecordEnd::Samples => "sample limit",
        RecordEnd::Interrupted => "interrupted",
    };
    eprintln!(
        "recorded {} samples ({:.3} s daemon time) to {}; {} gaps in seq ({} samples lost); ended: {end}",
        summary.rows,
        summary.duration_s,
        path.display(),
        summary.gaps,
        summary.lost
    );
}

struct DemoArgs {
    realtime: bool,
    out: PathBuf,
    osifd: Option<PathBuf>,
    config: Option<PathBuf>,
    scenarios: Option<PathBuf>,
    speed: Option<f64>,
    prefix: String,
}

/// Waits (wall clock, bounded) until the daemon answers `Status` and publishes state.
fn wait_for_daemon(daemon: &mut DaemonChild, prefix: &str) -> Result<Client, Error> {
    let limit = Duration::from_secs(60);
    let start = Instant::now();
    let mut last_err = String::from("not started");
    while start.elapsed() < limit {
        daemon.check_running()?;
        match Client::connect_with_prefix(prefix) {
            Ok(mut client) => {
                let ready = client.status().and_then(|_| {
                    let mut stream = client.state_stream()?;
                    stream.wait_for_sample(&mut client, Duration::from_millis(500))
                });
                match ready {
                    Ok(_) => return Ok(client),
                    Err(e) => last_err = e.to_string(),
                }
            }
            Err(e) => last_err = e.to_string(),
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    Err(Error::DaemonProcess(format!(
        "osifd did not come up within {} s (last: {last_err})",
        limit.as_secs()
    )))
}

fn demo_task(
    args: &DemoArgs,
    osifd: &Path,
    name: &str,
    scenario: &str,
    request: TaskRequest,
) -> Result<TaskSummary, Error> {
    // A file of --scenarios DIR, else the built-in scenario of that name.
    let scenario = match &args.scenarios {
        Some(dir) => dir.join(format!("{scenario}.toml")),
        None => PathBuf::from(scenario),
    };
    let mut daemon_args: Vec<OsString> = Vec::new();
    let config = args.config.clone().or_else(|| {
        let p = PathBuf::from("config/osifd.toml");
        p.is_file().then_some(p)
    });
    if let Some(c) = config {
        daemon_args.push("--config".into());
        daemon_args.push(c.into());
    }
    for a in ["--hal", "sim", "--scenario"] {
        daemon_args.push(a.into());
    }
    daemon_args.push(scenario.into_os_string());
    daemon_args.push("--clock".into());
    daemon_args.push(if args.realtime { "auto" } else { "lockstep" }.into());
    if let (Some(speed), false) = (args.speed, args.realtime) {
        daemon_args.push("--speed".into());
        daemon_args.push(speed.to_string().into());
    }
    if !args.prefix.is_empty() {
        // the daemon's (hidden) service-name prefix, so a demo can run beside another daemon
        daemon_args.push("--prefix".into());
        daemon_args.push(args.prefix.clone().into());
    }
    println!(
        "== {name}: starting {} {}",
        osifd.display(),
        daemon_args
            .iter()
            .map(|a| a.to_string_lossy().into_owned())
            .collect::<Vec<_>>()
            .join(" ")
    );
    let log_path = args.out.join(format!("osifd-{name}.log"));
    println!("   daemon log: {}", log_path.display());
    let mut daemon = DaemonChild::spawn_logging(osifd, &daemon_args, Some(&log_path))?;
    let mut client = wait_for_daemon(&mut daemon, &args.prefix)?;
    let csv_path = args.out.join(format!("{name}.csv"));
    let svg_path = args.out.join(format!("{name}.svg"));
    let mut csv = CsvWriter::create(&csv_path)?;
    let mut rows = Vec::new();
    let result = run_task_printing(&mut client, &request, |s, p| {
        csv.write_state(s)?;
        if p.started {
            rows.push(row_of(s));
        }
        Ok(())
    });
    let csv_rows = csv.rows();
    csv.finish()?;
    drop(client);
    let stopped = daemon.terminate(Duration::from_secs(10));
    let summary = match &result {
        Ok(s) => Some(s.clone()),
        Err(e) => e.summary().cloned(),
    };
    if let Some(s) = &summary {
        print_summary(s);
    }
    if !rows.is_empty() {
        let file_rows = read_rows(&csv_path)?;
        let refs = PlotRefs {
            f_imp: Some(request.params.f_imp_max),
            f_ref: Some(request.params.f_ref),
        };
        plot_svg(
            &file_rows,
            &svg_path,
            refs,
            &format!("{name}: contact force"),
        )?;
        let m = task_metrics(&rows, request.params.f_imp_max, request.params.f_ref);
        print_task_metrics(&m, request.params.f_imp_max);
        println!(
            "recorded           {csv_rows} samples to {}, plot {}",
            csv_path.display(),
            svg_path.display()
        );
        if let Some(s) = &summary
            && s.lost > 0
        {
            println!(
                "note               {} samples were overwritten before this client read them \
                     ({} gaps){}",
                s.lost,
                s.gaps,
                if args.realtime {
                    ""
                } else {
                    ": lockstep runs faster than the client drains; use --speed 1 or --realtime for a complete record"
                }
            );
        }
    }
    match stopped {
        Ok(status) => println!("daemon stopped: {status}"),
        Err(e) => eprintln!("osif: {e}"),
    }
    result
}

fn demo(args: &DemoArgs) -> Result<i32, Error> {
    let osifd = match &args.osifd {
        Some(p) => p.clone(),
        None => default_osifd_path()?,
    };
    if let Ok(mut c) = Client::connect_with_prefix(&args.prefix)
        && c.status().is_ok()
    {
        return Err(Error::DaemonProcess(
            "a daemon is already running on the osif services; stop it first (the demo starts its own)"
                .into(),
        ));
    }
    std::fs::create_dir_all(&args.out).map_err(|e| Error::Io {
        what: format!("create {}", args.out.display()),
        source: e,
    })?;
    let probe = TaskParamsV2 {
        f_imp_max: 10.0,
        f_ref: 30.0,
        hold_s: 2.0,
        max_travel_m: 0.1,
        timeout_s: 60.0,
        depth_m: 0.0,
        ..TaskParamsV2::base_down()
    };
    let assemble = TaskParamsV2 {
        depth_m: 0.05,
        ..probe
    };
    let tasks = [
        ("probe", "probe-10n", TaskRequest::probe(probe)),
        (
            "assemble",
            "assemble-precollision",
            TaskRequest::assemble(assemble),
        ),
    ];
    let mut first_error: Option<Error> = None;
    for (name, scenario, request) in tasks {
        match demo_task(args, &osifd, name, scenario, request) {
            Ok(_) => println!("== {name}: completed\n"),
            Err(e) => {
                eprintln!("== {name}: {e}\n");
                let stop = matches!(e, Error::Interrupted | Error::DaemonProcess(_));
                first_error.get_or_insert(e);
                if stop {
                    break;
                }
            }
        }
    }
    match first_error {
        None => Ok(exit::OK),
        Some(e) => Ok(e.exit_code()),
    }
}

// ---- experiments (in-process, no daemon) ---------------------------------------------------

#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct ExperimentArgs {
    #[command(subcommand)]
    cmd: Option<ExperimentCmd>,
    /// Scenario: a file, or a built-in name such as probe-10n (`osif builtin list`).
    #[arg(long, required = true)]
    scenario: Option<PathBuf>,
    /// The task.
    #[arg(long, required = true, value_parser = ["probe", "assemble"])]
    task: Option<String>,
    /// External-torque estimate (default: the config's, "ekf").
    #[arg(long, value_parser = ["ekf", "observer", "sensor"])]
    estimator: Option<String>,
    /// Impact force limit f_ref_imp, N (default 10).
    #[arg(long = "f-imp")]
    f_imp: Option<f64>,
    /// Force reference f_ref, N (default 30).
    #[arg(long = "f-ref")]
    f_ref: Option<f64>,
    /// Hold time at f_ref, s (default 2).
    #[arg(long)]
    hold: Option<f64>,
    /// Overrides the scenario's simulator seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Daemon config file (default: the built-in defaults, as an empty osifd.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Impact -> force handoff override: "bumpless" (osif) or "paper".
    #[arg(long, value_parser = ["bumpless", "paper"])]
    handoff: Option<String>,
    /// Output directory.
    #[arg(long, required = true)]
    out: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum ExperimentCmd {
    /// The paper's section IX in order, to DIR/report.md with the plots.
    Paper {
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Directory of the shipped scenarios' files (default: the built-in scenarios).
        #[arg(long)]
        scenarios: Option<PathBuf>,
    },
    /// Probes over surface stiffness and standoff, impact limit and force reference, plant
    /// (noise, model error, friction, payload) and seed, in parallel: sweep.csv and sweep.md
    /// with pass/fail per goal.
    Sweep {
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// The 12-case subset the tests assert (instead of 288).
        #[arg(long)]
        quick: bool,
        /// Directory of the shipped scenarios' files (default: the built-in scenarios).
        #[arg(long)]
        scenarios: Option<PathBuf>,
    },
}

/// The demo's per-task summary: the contact metrics from the simulator's ground truth.
fn print_task_metrics(m: &TaskMetrics, f_imp: f64) {
    let ms = |v: Option<f64>| v.map_or("n/a".to_owned(), |x| format!("{:.1} ms", x * 1e3));
    match (m.impact_peak_n, m.max_force_n) {
        (Some(peak), Some(max)) => println!(
            "impact peak        {peak:.2} N true ({:.2} of the {f_imp:.1} N limit: {}), max force {max:.2} N",
            peak / f_imp,
            if peak <= f_imp { "within" } else { "EXCEEDED" }
        ),
        _ => println!("impact peak        n/a (no contact, or no ground truth in the recording)"),
    }
    match m.final_force_error_n {
        Some(e) => println!(
            "final force error  {e:.3} N (mean |f - f_ref| over the last 1 s of hold, {})",
            if m.error_is_true { "true" } else { "estimated" }
        ),
        None => println!("final force error  n/a (no hold phase)"),
    }
    println!(
        "estimate lag       {}  contact -> force mode {}  false switches {}",
        ms(m.estimate_lag_s),
        ms(m.contact_to_force_mode_s),
        m.false_switches
    );
    if let (Some(t), Some(d)) = (m.time_to_contact_s, m.standoff_m) {
        println!(
            "time to contact    {t:.2} s over {:.1} mm from the end of the tare",
            d * 1e3
        );
    }
    println!("switches           {}", m.switches);
}

fn print_metrics(m: &experiment::Metrics) {
    let ms = |v: Option<f64>| v.map_or("-".to_owned(), |x| format!("{:.1} ms", x * 1e3));
    let n = |v: Option<f64>| v.map_or("-".to_owned(), |x| format!("{x:.3}"));
    println!(
        "completed {}  faults {}  switches {} (false {})",
        m.task_completed, m.faults, m.phase_switches, m.false_switches
    );
    println!(
        "impact peak {} N (limit {:.0} N, ratio {})  max force {} N  approach {} m/s",
        n(m.impact_peak_n),
        m.f_ref_imp_n,
        n(m.impact_ratio),
        n(m.max_force_n),
        n(m.approach_speed_mps)
    );
    println!(
        "steady-state error {} N  overshoot {} %  settling {} s  wrench RMSE {} N",
        n(m.steady_state_force_error_n),
        n(m.force_overshoot_pct),
        n(m.settling_time_s),
        n(m.wrench_rmse_n)
    );
    println!(
        "time to contact {} s over {} m  estimate lag {}  contact -> force mode {}",
        n(m.time_to_contact_s),
        n(m.standoff_m),
        ms(m.estimate_lag_s),
        ms(m.contact_to_force_mode_s)
    );
}

/// As `osif probe` exits for the same outcome; a run that faulted on the way to another abort
/// is a fault, and one still running at its time limit a timeout.
fn outcome_exit(run: &experiment::Run) -> i32 {
    match run.outcome_code() {
        None => exit::TIMEOUT,
        Some(o) if o != TaskOutcomeCode::Completed && !run.fault_codes.is_empty() => exit::FAULT,
        Some(o) => exit::for_outcome(o),
    }
}

fn experiment_cmd(a: &ExperimentArgs) -> i32 {
    let r = (|| -> Result<i32, String> {
        match &a.cmd {
            Some(ExperimentCmd::Paper { out, scenarios }) => {
                experiment::paper::run_report(scenarios.as_deref(), out)
                    .map_err(|e| e.to_string())?;
                println!("report written to {}", out.join("report.md").display());
                Ok(exit::OK)
            }
            Some(ExperimentCmd::Sweep {
                out,
                quick,
                scenarios,
            }) => {
                let base = experiment::shipped_or_builtin(
                    scenarios.as_deref(),
                    "probe-10n",
                    TaskKind::Probe,
                )
                .map_err(|e| e.to_string())?;
                let res =
                    experiment::sweep::sweep(&base, *quick, out).map_err(|e| e.to_string())?;
                let pass = res
                    .iter()
                    .filter(|r| experiment::sweep::Verdict::of(&r.metrics).all())
                    .count();
                println!(
                    "{} cases, {pass} pass every goal; {} and {}",
                    res.len(),
                    out.join("sweep.md").display(),
                    out.join("sweep.csv").display()
                );
                Ok(exit::OK)
            }
            None => {
                let (Some(scn), Some(task), Some(out)) = (&a.scenario, &a.task, &a.out) else {
                    return Err("--scenario, --task and --out are required".into());
                };
                let kind = TaskKind::from_name(task).ok_or("--task: probe or assemble")?;
                let mut i =
                    experiment::Inputs::from_scenario(scn, kind).map_err(|e| e.to_string())?;
                if let Some(c) = &a.config {
                    i.config_toml = Some(experiment::read_text(c).map_err(|e| e.to_string())?);
                }
                i.estimator.clone_from(&a.estimator);
                i.handoff.clone_from(&a.handoff);
                if let Some(v) = a.f_imp {
                    i.f_imp_n = v;
                }
                if let Some(v) = a.f_ref {
                    i.f_ref_n = v;
                }
                if let Some(v) = a.hold {
                    i.hold_s = v;
                }
                i.seed = a.seed;
                let run = experiment::run(&i, true).map_err(|e| e.to_string())?;
                let m = experiment::write_outputs(&run, out).map_err(|e| e.to_string())?;
                println!(
                    "{} {} ({}): {}",
                    i.name,
                    i.task,
                    i.estimator_name().map_err(|e| e.to_string())?,
                    experiment::outcome_text(run.outcome)
                );
                print_metrics(&m);
                println!("written to {}", out.display());
                Ok(outcome_exit(&run))
            }
        }
    })();
    r.unwrap_or_else(|e| {
        eprintln!("osif: experiment: {e}");
        exit::OTHER
    })
}

fn replay_cmd(dir: &Path, out: &Path) -> i32 {
    match experiment::replay(dir, out) {
        Ok((run, same)) => {
            println!(
                "replayed {} ({}): telemetry {}",
                run.inputs.name,
                experiment::outcome_text(run.outcome),
                if same {
                    "bit-identical"
                } else {
                    "DIFFERS from the recording"
                }
            );
            if same { exit::OK } else { exit::OTHER }
        }
        Err(e) => {
            eprintln!("osif: replay: {e}");
            exit::OTHER
        }
    }
}
