//! `osifd`: the osif real-time daemon.
//!
//! ```text
//! osifd [--config FILE] [--hal sim|franka] [--host ADDR] [--scenario FILE]
//!       [--clock auto|nanosleep|lockstep] [--speed X] [--realtime enforce|ignore]
//!       [--check-config] [--print-config]
//! ```
//! `--scenario` takes a file or a built-in name (`probe-10n`); without `--config` osifd runs
//! the built-in reference configuration, which `--print-config` prints.
//! Command-line flags override the config file. Exit codes: 0 clean shutdown (SIGINT/SIGTERM),
//! 1 runtime error, 2 bad configuration or arguments.

// osifd never panics on a bad input: errors are reported with an exit code.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use clap::Parser;
use osif_daemon::config::{ClockKind, DaemonConfig, HalKind, RealtimePolicy};
use osif_daemon::daemon::{RunOptions, run};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Parser, Debug)]
#[command(
    name = "osifd",
    version,
    about = "osif real-time daemon: sensorless impact/force control of a robot arm"
)]
struct Args {
    /// Configuration file (TOML; see config/osifd.toml). Without it: the defaults, the
    /// built-in reference file (--print-config).
    #[arg(long)]
    config: Option<PathBuf>,
    /// HAL: "sim" (the simulated Panda) or "franka" (a Franka arm over the FCI).
    #[arg(long, value_parser = ["sim", "franka"])]
    hal: Option<String>,
    /// The Franka control box's address, optionally ADDR:PORT (hal.franka.host).
    #[arg(long)]
    host: Option<String>,
    /// Scenario of the simulated world (sim only): a file, or a built-in name such as
    /// probe-10n (`osif builtin list`).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Loop pacing.
    #[arg(long, value_parser = ["auto", "nanosleep", "lockstep"])]
    clock: Option<String>,
    /// Lockstep speed: simulated seconds per wall-clock second (0 = as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Real-time policy.
    #[arg(long, value_parser = ["enforce", "ignore"])]
    realtime: Option<String>,
    /// Validate the configuration and exit.
    #[arg(long)]
    check_config: bool,
    /// Print the built-in reference configuration (every key, its default and what it does)
    /// and exit: a starting point for your own --config file.
    #[arg(long, exclusive = true)]
    print_config: bool,
    /// Service-name prefix (to run isolated daemons side by side, e.g. in tests).
    #[arg(long, default_value = "", hide = true)]
    prefix: String,
    /// Stop after this many cycles (tests, benchmarks).
    #[arg(long, hide = true)]
    cycles: Option<u64>,
    /// Write the RT loop's timing histograms to this file when it ends (benchmarks).
    #[arg(long, hide = true)]
    timing_report: Option<PathBuf>,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// `--check-config` also finds and validates the simulated world (a file or a built-in name).
fn check_scenario(cfg: &DaemonConfig) {
    if cfg.hal.kind == HalKind::Sim
        && let Err(e) = osif_sim::Scenario::load(&cfg.hal.scenario)
    {
        eprintln!("osifd: hal.scenario: {e}");
        std::process::exit(2);
    }
}

fn main() {
    let args = Args::parse();
    if args.print_config {
        print!("{}", osif_daemon::config::REFERENCE_TOML);
        return;
    }
    let mut cfg = match &args.config {
        Some(p) => DaemonConfig::from_file(p),
        None => Ok(DaemonConfig::default()),
    }
    .unwrap_or_else(|e| {
        eprintln!("osifd: {e}");
        std::process::exit(2)
    });
    if let Some(h) = &args.hal {
        cfg.hal.kind = if h == "franka" {
            HalKind::Franka
        } else {
            HalKind::Sim
        };
    }
    if let Some(h) = &args.host {
        cfg.hal.franka.host = h.clone();
    }
    if let Some(s) = &args.scenario {
        cfg.hal.scenario = s.clone();
    }
    if let Some(c) = &args.clock {
        cfg.rt.clock = match c.as_str() {
            "lockstep" => ClockKind::Lockstep,
            "nanosleep" => ClockKind::Nanosleep,
            _ => ClockKind::Auto,
        };
    }
    if let Some(r) = &args.realtime {
        cfg.rt.realtime = if r == "enforce" {
            RealtimePolicy::Enforce
        } else {
            RealtimePolicy::Ignore
        };
    }
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        eprintln!("osifd: --speed must be a finite number >= 0");
        std::process::exit(2);
    }
    if let Err(e) = cfg.validate() {
        eprintln!("osifd: {e}");
        std::process::exit(2);
    }
    if args.check_config {
        check_scenario(&cfg);
        println!("configuration OK");
        return;
    }
    use std::io::IsTerminal;
    tracing_subscriber::fmt()
        .with_max_level(cfg.log.level.to_tracing())
        .with_target(false)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    // SAFETY: installing a handler that only stores to an atomic (async-signal-safe).
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    // Before the first non-RT thread (the watcher below) starts, so all of them inherit it.
    let _ = osif_daemon::daemon::place_non_rt_threads(&mut cfg);
    let stop = Arc::new(AtomicBool::new(false));
    let watcher = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            while !STOP.load(Ordering::Relaxed) {
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
            stop.store(true, Ordering::Relaxed);
        })
    };
    let opts = RunOptions {
        prefix: args.prefix,
        speed: args.speed,
        max_cycles: args.cycles,
        timing_report: args.timing_report,
    };
    let result = run(&cfg, &opts, stop);
    STOP.store(true, Ordering::Relaxed);
    let _ = watcher.join();
    if let Err(e) = result {
        tracing::error!("{e}");
        eprintln!("osifd: {e}");
        std::process::exit(1);
    }
}
