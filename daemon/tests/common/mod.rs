//! osifd as a real process, and a raw iceoryx2 client speaking the wire protocol (independent
//! of the `osif` CLI), for the daemon's process tests. Every wait is bounded; every test has a
//! watchdog (`osif_testkit::Watchdog`, which also kills the osifd it started).

#![allow(dead_code)]

use iceoryx2::prelude::*;
use osif_msgs::ipc as osif_ipc;
use osif_msgs::*;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use osif_testkit::paths::repo;
use osif_testkit::watchdog::{KillOnAbort, kill_on_abort};

/// The longest one [`RawClient::drain`] runs (the client's `osif_client::DRAIN_BUDGET`; this
/// crate cannot depend on the client, which depends on it).
pub const DRAIN_BUDGET: Duration = Duration::from_millis(20);

/// The `osif` binary of this build (cargo builds every bin of the workspace before the tests of
/// `cargo test --workspace`; a narrower invocation builds it here, and so does a tree where it is
/// older than this build's osifd: both embed the daemon library, so it may be stale). Checked
/// once per test binary.
pub fn osif_bin() -> std::path::PathBuf {
    static CHECKED: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    CHECKED
        .get_or_init(|| {
            let osifd = std::path::PathBuf::from(env!("CARGO_BIN_EXE_osifd"));
            let osif = osifd.with_file_name("osif");
            let modified =
                |p: &std::path::Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
            let stale = match (modified(&osif), modified(&osifd)) {
                (Some(cli), Some(daemon)) => cli < daemon,
                _ => true,
            };
            if stale {
                let release = osifd.to_string_lossy().contains("/release/");
                let mut c = Command::new(env!("CARGO"));
                c.args(["build", "-p", "osif-cli", "--bin", "osif"]);
                if release {
                    c.arg("--release");
                }
                assert!(c.status().unwrap().success(), "building the osif CLI");
            }
            osif
        })
        .clone()
}

/// A running osifd (killed by a watchdog that fires).
pub struct Daemon {
    pub child: Child,
    pub prefix: String,
    _kill_on_abort: KillOnAbort,
}

impl Daemon {
    /// Starts osifd in lockstep at `speed` (0 = as fast as possible) on `scenario`.
    pub fn start(prefix: &str, scenario: &str, speed: f64) -> Self {
        Self::spawn(prefix, scenario, speed, None)
    }

    /// As [`Daemon::start`], with `config` (TOML text, e.g. `"[lease]\ntimeout-ms = 2000"`)
    /// as its configuration file; the flags still choose the HAL, scenario and clock.
    pub fn start_with_config(prefix: &str, scenario: &str, speed: f64, config: &str) -> Self {
        let path = std::env::temp_dir().join(format!(
            "osif-test-{}-{}.toml",
            std::process::id(),
            prefix.replace('/', "_")
        ));
        std::fs::write(&path, config).unwrap();
        Self::spawn(prefix, scenario, speed, Some(&path))
    }

    /// As [`Daemon::start_with_config`], on the scenario file at `scenario_path` (a test's
    /// own world, e.g. a shipped scenario with an undeclared payload).
    pub fn start_on_scenario_file(
        prefix: &str,
        scenario_path: &std::path::Path,
        speed: f64,
        config: &str,
    ) -> Self {
        let path = std::env::temp_dir().join(format!(
            "osif-test-{}-{}.toml",
            std::process::id(),
            prefix.replace('/', "_")
        ));
        std::fs::write(&path, config).unwrap();
        Self::spawn_at(prefix, &scenario_path.to_string_lossy(), speed, Some(&path))
    }

    fn spawn(prefix: &str, scenario: &str, speed: f64, config: Option<&std::path::Path>) -> Self {
        // A shipped scenario's name, or a path to a file (with a slash in it).
        let path = if scenario.contains('/') {
            scenario.to_string()
        } else {
            format!("config/scenarios/{scenario}.toml")
        };
        Self::spawn_at(prefix, &path, speed, config)
    }

    fn spawn_at(
        prefix: &str,
        scenario_path: &str,
        speed: f64,
        config: Option<&std::path::Path>,
    ) -> Self {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_osifd"));
        if let Some(path) = config {
            cmd.arg("--config").arg(path);
        }
        let child = cmd
            .current_dir(repo())
            .args([
                "--hal",
                "sim",
                "--scenario",
                scenario_path,
                "--clock",
                "lockstep",
                "--speed",
                &speed.to_string(),
                "--prefix",
                prefix,
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        Self {
            _kill_on_abort: kill_on_abort(child.id()),
            child,
            prefix: prefix.to_string(),
        }
    }

    pub fn terminate(&mut self) -> Option<i32> {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(s)) = self.child.try_wait() {
                return s.code();
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        None
    }

    pub fn kill9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

pub struct RawClient {
    pub node: Node<osif_msgs::ipc::Ipc>,
    pub client: iceoryx2::port::client::Client<osif_msgs::ipc::Ipc, CommandV2, (), ReplyV1, ()>,
    pub state: iceoryx2::port::subscriber::Subscriber<osif_msgs::ipc::Ipc, StateV3, ()>,
    pub id: u64,
    pub token: u64,
    seq: u64,
}

impl RawClient {
    pub fn connect(prefix: &str, id: u64) -> Self {
        set_log_level(LogLevel::Error);
        let node = NodeBuilder::new()
            .config(&Config::default())
            .create::<osif_msgs::ipc::Ipc>()
            .unwrap();
        let client = osif_ipc::command_service(&node, prefix)
            .unwrap()
            .client_builder()
            .create()
            .unwrap();
        let state = osif_ipc::state_service(&node, prefix)
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();
        Self {
            node,
            client,
            state,
            id,
            token: 0,
            seq: 0,
        }
    }

    /// Sends a command and waits for its reply (None: no reply in time).
    pub fn command(&mut self, kind: CommandKind, params: TaskParamsV2) -> Option<ReplyV1> {
        self.seq += 1;
        let mut c = CommandV2::zeroed();
        c.client_id = self.id;
        c.lease_token = self.token;
        c.request_seq = self.seq;
        c.kind = kind as u32;
        c.wire_version = WIRE_VERSION;
        c.params = params;
        let start = Instant::now();
        // A request sent while no server is connected reaches nobody: wait for the daemon.
        let pending = loop {
            let p = self.client.send_copy(c).ok()?;
            if p.number_of_server_connections() > 0 {
                break p;
            }
            if start.elapsed() > Duration::from_millis(2000) {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        while start.elapsed() < Duration::from_millis(2000) {
            if let Ok(Some(r)) = pending.receive() {
                let r = *r.payload();
                if r.lease_token != 0 {
                    self.token = r.lease_token;
                }
                return Some(r);
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        None
    }

    pub fn simple(&mut self, kind: CommandKind) -> Option<ReplyV1> {
        self.command(kind, TaskParamsV2::zeroed())
    }

    /// Waits for the daemon to publish (bounded).
    pub fn wait_for_state(&mut self, limit: Duration) -> Option<StateV3> {
        let start = Instant::now();
        while start.elapsed() < limit {
            if let Some(s) = self.latest() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        None
    }

    /// Drains the subscriber, returns the newest sample.
    pub fn latest(&mut self) -> Option<StateV3> {
        let mut last = None;
        while let Ok(Some(s)) = self.state.receive() {
            last = Some(*s.payload());
        }
        last
    }

    /// Drains the available samples into `f`, for at most [`DRAIN_BUDGET`] (as the client's
    /// `StateStream::drain`: a caller that renews a lease between drains keeps it even when the
    /// daemon publishes faster than `f` consumes).
    pub fn drain(&mut self, mut f: impl FnMut(&StateV3)) {
        let start = Instant::now();
        while let Ok(Some(s)) = self.state.receive() {
            f(s.payload());
            if start.elapsed() >= DRAIN_BUDGET {
                break;
            }
        }
    }
}

pub fn probe_params(f_imp: f64, f_ref: f64) -> TaskParamsV2 {
    let mut p = TaskParamsV2::base_down();
    p.f_imp_max = f_imp;
    p.f_ref = f_ref;
    p.hold_s = 1.0;
    p.max_travel_m = 0.05;
    p.timeout_s = 60.0;
    p.depth_m = 0.0;
    p
}

/// Summary of a task run watched through the state stream.
#[derive(Debug, Default)]
pub struct Watched {
    pub outcome: u32,
    pub samples: u64,
    pub gaps: u64,
    pub peak_true_before_switch: f64,
    pub hold_true_mean: f64,
    pub switched: bool,
    pub last: Option<StateV3>,
}

/// Renews the lease and watches the state until the task ends (bounded by `limit`).
pub fn run_until_done(c: &mut RawClient, limit: Duration) -> Watched {
    let start = Instant::now();
    let mut last_renew = Instant::now();
    let mut w = Watched::default();
    let mut last_seq = 0;
    let (mut hold_sum, mut hold_n) = (0.0, 0u64);
    let mut seen_running = false;
    while start.elapsed() < limit {
        if last_renew.elapsed() > Duration::from_millis(50) {
            c.simple(CommandKind::RenewLease);
            last_renew = Instant::now();
        }
        let mut done = false;
        c.drain(|s| {
            w.samples += 1;
            if last_seq != 0 && s.seq > last_seq + 1 {
                w.gaps += s.seq - last_seq - 1;
            }
            last_seq = s.seq;
            if s.mode == ModeCode::Force as u32 {
                w.switched = true;
            }
            if !w.switched && s.has_ground_truth {
                w.peak_true_before_switch = w.peak_true_before_switch.max(s.f_ext_true_o[2]);
            }
            if s.task_phase == 4 {
                hold_sum += s.f_ext_true_o[2];
                hold_n += 1;
            }
            if s.task_id != 0 && s.task_outcome == 0 {
                seen_running = true;
            }
            if seen_running && s.task_outcome != 0 {
                w.outcome = s.task_outcome;
                done = true;
            }
            w.last = Some(*s);
        });
        if done {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    w.hold_true_mean = hold_sum / hold_n.max(1) as f64;
    w
}

/// The shipped `probe-10n` scenario with its surface replaced by the plane `normal · p = height`
/// (normal unit, base frame), written to a temporary file named after `name`.
#[allow(dead_code)]
pub fn plane_scenario(name: &str, normal: [f64; 3], height: f64) -> std::path::PathBuf {
    let base = std::fs::read_to_string(repo().join("config/scenarios/probe-10n.toml")).unwrap();
    let text: String = base
        .lines()
        .map(|l| match l.split('=').next().map(str::trim) {
            Some("height") => format!("height = {height}"),
            Some("normal") => format!("normal = [{}, {}, {}]", normal[0], normal[1], normal[2]),
            _ => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let path = std::env::temp_dir().join(format!("osif-{name}-{}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs the `osif` CLI on `prefix` from a directory outside the repository; its output.
#[allow(dead_code)]
pub fn osif_cli(prefix: &str, args: &[&str]) -> std::process::Output {
    Command::new(osif_bin())
        .current_dir(std::env::temp_dir())
        .args(["--service-prefix", prefix])
        .args(args)
        .output()
        .unwrap()
}

/// The first `n` numbers after `key` in `text` (a CLI summary line).
#[allow(dead_code)]
pub fn numbers_after(text: &str, key: &str, n: usize) -> Vec<f64> {
    let i = text
        .find(key)
        .unwrap_or_else(|| panic!("{key:?} in {text}"))
        + key.len();
    text[i..]
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == '+'))
        .filter(|s| !s.is_empty() && *s != "-" && *s != "+")
        .take(n)
        .map(|s| s.parse().unwrap())
        .collect()
}
