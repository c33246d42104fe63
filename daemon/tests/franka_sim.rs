//! osifd with `--hal franka` against franka-sim 1.1.7 on 127.0.0.1 (one server per test,
//! every test with a watchdog): the arm held with the controller running for 10 s (drift
//! bound, loop rate and success rate reported); a probe in free space ends at max travel with
//! "no contact" (franka-sim has no contacts); a stall of osifd (SIGSTOP/SIGCONT, 50 ms, or 40 of
//! franka-sim's cycles when it runs slower than real time) with
//! enforcement on gives the communication-constraints reflex, osifd goes to Fault and
//! `osif recover` brings it back.
//!
//! Without franka-sim: a loud SKIPPED banner (and a failure when `CI=true`).
//!
//! The tests run one at a time (each is a 1 kHz Python server plus osifd: three at once
//! saturate two cores). The hold and the probe test what osifd does under control, not how the
//! host schedules: an attempt that ends in franka-sim's communication-constraints reflex (the
//! host stalled osifd ≥ 20 ms, which a loaded VM does every few minutes) is repeated, at most
//! [`ATTEMPTS`] times; the stall test asserts that reflex itself.

mod common;

use common::*;
use osif_msgs::{RobotStateCode, StateV3};
use osif_testkit::franka_sim::{SimEnv, SimServer, reflex_stall, sim_env_or_skip};
use osif_testkit::paths::repo;
use osif_testkit::watchdog::{KillOnAbort, kill_on_abort};
use osif_testkit::{Watchdog, unique_prefix};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Attempts of a test whose run the host disturbed (see the module docs).
const ATTEMPTS: usize = 3;

/// One franka-sim test at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

const COMM_REFLEX: &str = "communication constraints violation";

/// The host stalled osifd long enough for franka-sim's reflex.
fn host_stalled(s: &StateV3) -> bool {
    osif_msgs::robot_fault_name(s.robot_fault) == Some(COMM_REFLEX)
}

/// Runs `attempt` until it is not disturbed by a host stall (`Err`), at most [`ATTEMPTS`] times.
fn repeat_if_disturbed(name: &str, mut attempt: impl FnMut() -> Result<(), String>) {
    for i in 1..=ATTEMPTS {
        match attempt() {
            Ok(()) => return,
            Err(why) => println!("{name}: attempt {i} disturbed by the host ({why}), repeating"),
        }
    }
    panic!("{name}: every one of {ATTEMPTS} attempts was disturbed by a host stall");
}

macro_rules! sim_or_skip {
    ($name:expr) => {
        match sim_env_or_skip($name).unwrap() {
            Some(env) => env,
            None => return,
        }
    };
}

/// osifd on the franka HAL at `host` (realtime of the FCI client ignored: no PREEMPT_RT here;
/// killed by a watchdog that fires).
struct Osifd {
    child: Child,
    log: PathBuf,
    _kill_on_abort: KillOnAbort,
}

impl Osifd {
    fn start(prefix: &str, host: &str, test: &str) -> Self {
        let dir = std::env::temp_dir();
        let config = dir.join(format!("osif-franka-{test}-{}.toml", std::process::id()));
        std::fs::write(
            &config,
            format!(
                "[hal]\nkind = \"franka\"\n[hal.franka]\nhost = \"{host}\"\nrealtime = \"ignore\"\n"
            ),
        )
        .unwrap();
        let log = dir.join(format!("osif-franka-{test}-{}.log", std::process::id()));
        let out = std::fs::File::create(&log).unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_osifd"))
            .current_dir(repo())
            .arg("--config")
            .arg(&config)
            .args(["--prefix", prefix])
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .unwrap();
        Self {
            _kill_on_abort: kill_on_abort(child.id()),
            child,
            log,
        }
    }

    fn signal(&self, sig: &str) {
        let ok = Command::new("kill")
            .args([sig, &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Osifd {
    fn drop(&mut self) {
        self.signal("-CONT");
        self.signal("-TERM");
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Waits for a state matching `f`.
fn wait_for(c: &mut RawClient, limit: Duration, f: impl Fn(&StateV3) -> bool) -> Option<StateV3> {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if let Some(s) = c.latest()
            && f(&s)
        {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

fn osif(prefix: &str, args: &[&str]) -> (Option<i32>, String) {
    let o = Command::new(osif_bin())
        .current_dir(repo())
        .args(["--service-prefix", prefix])
        .args(args)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.code(), text)
}

#[test]
fn osifd_holds_the_arm_for_10_s_paced_by_the_robot() {
    let _serial = serial();
    let _w = Watchdog::arm(
        "osifd_holds_the_arm_for_10_s_paced_by_the_robot",
        Duration::from_secs(180 * ATTEMPTS as u64),
    );
    let env = sim_or_skip!("osifd_holds_the_arm_for_10_s_paced_by_the_robot");
    repeat_if_disturbed("hold", || hold_attempt(&env));
}

fn hold_attempt(env: &SimEnv) -> Result<(), String> {
    let sim = SimServer::start(env, true).unwrap();
    let prefix = unique_prefix("franka-hold");
    let d = Osifd::start(&prefix, &sim.address(), "hold");
    let mut c = RawClient::connect(&prefix, 7);
    let first = c.wait_for_state(Duration::from_secs(30));
    assert!(first.is_some(), "osifd publishes state; log:\n{}", d.log());
    // Let the controller settle, then measure 10 s.
    std::thread::sleep(Duration::from_millis(500));
    let s0 = c.wait_for_state(Duration::from_secs(5)).unwrap();
    let t0 = Instant::now();
    let (mut max_dp, mut min_pct) = (0.0f64, 100u8);
    let mut stalled = false;
    while t0.elapsed() < Duration::from_secs(10) {
        c.drain(|s| {
            stalled |= host_stalled(s);
            let dp = (0..3)
                .map(|i| (s.o_p_tcp[i] - s0.o_p_tcp[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            max_dp = max_dp.max(dp);
            min_pct = min_pct.min(s.command_success_pct);
        });
        std::thread::sleep(Duration::from_millis(20));
    }
    let s1 = c.wait_for_state(Duration::from_secs(5)).unwrap();
    if stalled || host_stalled(&s1) {
        return Err(format!(
            "{COMM_REFLEX} reflex; robot-counted longest miss run {}",
            s1.longest_miss_run
        ));
    }
    let secs = s1.time_s - s0.time_s;
    let wall = t0.elapsed().as_secs_f64();
    let rate = (s1.cycles - s0.cycles) as f64 / wall;
    let robot_ms = secs * 1e3;
    let lost = s1.missed_deadlines - s0.missed_deadlines;
    println!(
        "hold 10 s: loop {rate:.0} Hz ({} cycles in {wall:.2} s wall, {robot_ms:.0} ms robot time), \
         robot-counted lost cycles {lost} (longest run {}), success rate now {:.2}, worst {:.2}, \
         TCP drift max {:.3} mm, mode {:?}, FCI {}",
        s1.cycles - s0.cycles,
        s1.longest_miss_run,
        f64::from(s1.command_success_pct) / 100.0,
        f64::from(min_pct) / 100.0,
        max_dp * 1e3,
        osif_msgs::robot_mode_name(s1.robot_mode),
        s1.fci_version
    );
    assert_eq!(
        s1.robot_state().ok(),
        Some(RobotStateCode::Idle),
        "{}",
        d.log()
    );
    assert_eq!(osif_msgs::robot_mode_name(s1.robot_mode), Some("move"));
    assert_eq!(s1.fci_version, 10);
    assert!(
        rate > 300.0,
        "the robot paces osifd near 1 kHz ({rate:.0} Hz)"
    );
    assert!(
        max_dp < 2e-3,
        "the hold drifts {:.3} mm (< 2 mm)",
        max_dp * 1e3
    );
    let (code, text) = osif(&prefix, &["status"]);
    println!("{text}");
    assert_eq!(code, Some(0));
    assert!(text.contains("mode move, FCI version 10"), "{text}");
    Ok(())
}

#[test]
fn a_probe_in_free_space_ends_at_max_travel_with_no_contact() {
    let _serial = serial();
    let _w = Watchdog::arm(
        "a_probe_in_free_space_ends_at_max_travel_with_no_contact",
        Duration::from_secs(240 * ATTEMPTS as u64),
    );
    let env = sim_or_skip!("a_probe_in_free_space_ends_at_max_travel_with_no_contact");
    repeat_if_disturbed("probe", || probe_attempt(&env));
}

fn probe_attempt(env: &SimEnv) -> Result<(), String> {
    let sim = SimServer::start(env, true).unwrap();
    let prefix = unique_prefix("franka-probe");
    let d = Osifd::start(&prefix, &sim.address(), "probe");
    let mut c = RawClient::connect(&prefix, 8);
    assert!(
        c.wait_for_state(Duration::from_secs(30)).is_some(),
        "{}",
        d.log()
    );
    let z0 = c.wait_for_state(Duration::from_secs(5)).unwrap().o_p_tcp[2];
    let (code, text) = osif(
        &prefix,
        &["probe", "--max-travel", "0.03", "--timeout", "60"],
    );
    println!("{text}");
    let s = c.wait_for_state(Duration::from_secs(5)).unwrap();
    println!(
        "probe: TCP z {z0:.4} -> {:.4} m, robot {:?}",
        s.o_p_tcp[2],
        s.robot_state()
    );
    if host_stalled(&s) {
        return Err(format!("{COMM_REFLEX} reflex; osif exit {code:?}"));
    }
    assert_eq!(code, Some(4), "aborted (exit 4); daemon log:\n{}", d.log());
    assert!(text.contains("no contact"), "{text}");
    assert!(
        z0 - s.o_p_tcp[2] > 0.02,
        "the TCP went down by about max travel"
    );
    Ok(())
}

#[test]
fn a_stall_faults_osifd_and_recover_brings_it_back() {
    let _serial = serial();
    let _w = Watchdog::arm(
        "a_stall_faults_osifd_and_recover_brings_it_back",
        Duration::from_secs(180),
    );
    let env = sim_or_skip!("a_stall_faults_osifd_and_recover_brings_it_back");
    let sim = SimServer::start(&env, true).unwrap();
    let prefix = unique_prefix("franka-stall");
    let d = Osifd::start(&prefix, &sim.address(), "stall");
    let mut c = RawClient::connect(&prefix, 9);
    assert!(
        c.wait_for_state(Duration::from_secs(30)).is_some(),
        "{}",
        d.log()
    );
    // Long enough in franka-sim's own cycles (`reflex_stall`).
    let (a, t_a) = (
        c.wait_for_state(Duration::from_secs(5)).unwrap(),
        Instant::now(),
    );
    std::thread::sleep(Duration::from_millis(500));
    let b = c.wait_for_state(Duration::from_secs(5)).unwrap();
    let rate = (b.cycles - a.cycles) as f64 / t_a.elapsed().as_secs_f64();
    let stall = reflex_stall(rate);
    println!(
        "stall: franka-sim paces osifd at {rate:.0} Hz: stopping osifd {:.0} ms",
        stall.as_secs_f64() * 1e3
    );
    d.signal("-STOP");
    std::thread::sleep(stall);
    let t_cont = Instant::now();
    d.signal("-CONT");
    let faulted = wait_for(&mut c, Duration::from_secs(10), |s| {
        s.robot_state().ok() == Some(RobotStateCode::Fault)
    });
    let fault_ms = t_cont.elapsed().as_secs_f64() * 1e3;
    let s = faulted.unwrap_or_else(|| panic!("osifd goes to Fault; log:\n{}", d.log()));
    println!(
        "stall: Fault seen by a client {fault_ms:.0} ms after SIGCONT, fault code {}, robot fault {:?}, mode {:?}",
        s.fault_code,
        osif_msgs::robot_fault_name(s.robot_fault),
        osif_msgs::robot_mode_name(s.robot_mode)
    );
    assert_eq!(
        osif_msgs::robot_fault_name(s.robot_fault),
        Some("communication constraints violation"),
        "{}",
        d.log()
    );
    let (code, text) = osif(&prefix, &["status"]);
    println!("{text}");
    assert_eq!(code, Some(0));
    assert!(
        text.contains("communication constraints violation"),
        "{text}"
    );
    // osifd survives: it still publishes, and recover brings control back.
    let t_rec = Instant::now();
    let (code, text) = osif(&prefix, &["recover"]);
    let recover_ms = t_rec.elapsed().as_secs_f64() * 1e3;
    println!("{text}");
    assert_eq!(code, Some(0), "recover: {text}\n{}", d.log());
    let back = wait_for(&mut c, Duration::from_secs(10), |s| {
        s.robot_state().ok() == Some(RobotStateCode::Idle)
            && s.robot_fault == 0
            && osif_msgs::robot_mode_name(s.robot_mode) == Some("move")
    });
    assert!(
        back.is_some(),
        "back to idle under control; log:\n{}",
        d.log()
    );
    let cycles = back.unwrap().cycles;
    std::thread::sleep(Duration::from_secs(1));
    let later = c.wait_for_state(Duration::from_secs(5)).unwrap();
    assert!(later.cycles > cycles + 300, "the loop runs again");
    assert_eq!(later.robot_state().ok(), Some(RobotStateCode::Idle));
    println!("recover: `osif recover` returned after {recover_ms:.0} ms");
}
