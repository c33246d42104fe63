//! A `franka-sim` 1.1.7 server on 127.0.0.1 for the end-to-end tests of the Franka HAL
//! (`osif-franka`) and of osifd with `--hal franka`.
//!
//! `.ci/run` installs franka-sim into a venv under `$HOME/.cache/osif/franka-sim-1.1.7`
//! (`OSIF_FRANKA_SIM` overrides the directory) and writes the offline MuJoCo model
//! `fr3.xml` there with `franka-hal/tests/sim/make_fr3_mjcf.py`; [`sim_env`] finds both (and
//! writes the model itself when only the venv is there). [`SimServer`] runs
//! `franka-hal/tests/sim/serve.py` on a free port and stops it with SIGTERM when dropped.
//!
//! When franka-sim is missing, [`sim_env_or_skip`] prints a loud SKIPPED banner and the test
//! returns early; with `CI=true` it is an error instead, so CI never passes without running
//! the tests.

use crate::watchdog::{KillOnAbort, kill_on_abort};
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The franka-sim version the tests are written against.
pub const FRANKA_SIM_VERSION: &str = "1.1.7";

/// Where franka-sim lives.
#[derive(Debug, Clone)]
pub struct SimEnv {
    /// The venv's Python.
    pub python: PathBuf,
    /// The offline FR3 model (`FR3_MJCF`).
    pub mjcf: PathBuf,
    /// `franka-hal/tests/sim/` (the launcher and the model script).
    pub scripts: PathBuf,
}

/// The cache directory of franka-sim (`OSIF_FRANKA_SIM`, else
/// `$HOME/.cache/osif/franka-sim-1.1.7`).
pub fn sim_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("OSIF_FRANKA_SIM") {
        return PathBuf::from(d);
    }
    let home = std::env::var_os("HOME").map_or_else(|| PathBuf::from("/tmp"), PathBuf::from);
    home.join(".cache")
        .join("osif")
        .join(format!("franka-sim-{FRANKA_SIM_VERSION}"))
}

fn scripts_dir() -> PathBuf {
    crate::paths::repo()
        .join("franka-hal")
        .join("tests")
        .join("sim")
}

/// Finds the franka-sim venv and its model (writing the model when it is missing).
pub fn sim_env() -> Result<SimEnv, String> {
    let dir = sim_dir();
    let python = dir.join("venv").join("bin").join("python");
    if !python.is_file() {
        return Err(format!(
            "franka-sim {FRANKA_SIM_VERSION} is not installed: no {} (`.ci/run` installs it)",
            python.display()
        ));
    }
    let ok = Command::new(&python)
        .args(["-c", "import franka_sim, mujoco"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !ok.success() {
        return Err(format!(
            "{} cannot import franka_sim and mujoco",
            python.display()
        ));
    }
    let scripts = scripts_dir();
    let mjcf = dir.join("fr3.xml");
    if !mjcf.is_file() {
        let o = Command::new(&python)
            .arg(scripts.join("make_fr3_mjcf.py"))
            .arg(&mjcf)
            .output()
            .map_err(|e| format!("cannot run make_fr3_mjcf.py: {e}"))?;
        if !o.status.success() {
            return Err(format!(
                "make_fr3_mjcf.py failed: {}",
                String::from_utf8_lossy(&o.stderr)
            ));
        }
    }
    Ok(SimEnv {
        python,
        mjcf,
        scripts,
    })
}

/// [`sim_env`], or `Ok(None)` after a loud SKIPPED banner when franka-sim is missing; an
/// error instead of the skip when `CI=true` (CI must run these tests).
pub fn sim_env_or_skip(test: &str) -> Result<Option<SimEnv>, String> {
    match sim_env() {
        Ok(env) => Ok(Some(env)),
        Err(why) => {
            let ci = std::env::var("CI").is_ok_and(|v| v == "true");
            let banner = "!".repeat(78);
            // Straight to the process's stderr: libtest captures `eprintln!` of passing
            // tests, and a skip must be seen.
            let text = format!(
                "\n{banner}\n!! SKIPPED {test}: {why}\n!! Install it: python3 -m venv {dir}/venv && \
                 {dir}/venv/bin/pip install franka-sim=={FRANKA_SIM_VERSION}\n{banner}\n",
                dir = sim_dir().display()
            );
            use std::io::Write;
            let _ = std::io::stderr().write_all(text.as_bytes());
            if ci {
                Err(format!(
                    "{test}: franka-sim is required when CI=true, and {why}"
                ))
            } else {
                Ok(None)
            }
        }
    }
}

/// A free TCP port on 127.0.0.1 (bound and released; good enough for tests).
pub fn free_port() -> Result<u16, String> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("no free port: {e}"))
}

/// A running franka-sim server. Dropping it stops it (SIGTERM, SIGKILL after 5 s); a
/// [`Watchdog`](crate::Watchdog) that fires kills it.
#[derive(Debug)]
pub struct SimServer {
    child: Option<(Child, KillOnAbort)>,
    /// The TCP command port on 127.0.0.1.
    pub port: u16,
    /// The server's stderr (its log).
    pub log: PathBuf,
}

impl SimServer {
    /// Starts a server on a free port; `enforce` = franka-sim's `enforce_comm_constraints`
    /// (20 consecutive missed cycles abort the motion). Waits until it accepts connections.
    pub fn start(env: &SimEnv, enforce: bool) -> Result<Self, String> {
        let port = free_port()?;
        let log =
            std::env::temp_dir().join(format!("osif-franka-sim-{}-{port}.log", std::process::id()));
        let err = std::fs::File::create(&log).map_err(|e| format!("{}: {e}", log.display()))?;
        let mut cmd = Command::new(&env.python);
        cmd.arg(env.scripts.join("serve.py"))
            .arg(port.to_string())
            .env("FR3_MJCF", &env.mjcf)
            .env("PYTHONUNBUFFERED", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(err);
        if !enforce {
            cmd.arg("--no-enforce");
        }
        let mut child = cmd
            .spawn()
            .map_err(|e| format!("cannot start franka-sim: {e}"))?;
        let stdout = child.stdout.take();
        let guard = kill_on_abort(child.id());
        let mut server = Self {
            child: Some((child, guard)),
            port,
            log,
        };
        let (tx, rx) = std::sync::mpsc::channel();
        if let Some(out) = stdout {
            std::thread::spawn(move || {
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    if line.starts_with("READY") || line.starts_with("NOT READY") {
                        let _ = tx.send(line.starts_with("READY"));
                    }
                }
            });
        }
        match rx.recv_timeout(Duration::from_secs(90)) {
            Ok(true) => Ok(server),
            _ => {
                server.stop();
                Err(format!(
                    "franka-sim did not start; its log:\n{}",
                    std::fs::read_to_string(&server.log).unwrap_or_default()
                ))
            }
        }
    }

    /// `127.0.0.1:PORT`, the `host` to give the HAL.
    pub fn address(&self) -> String {
        format!("127.0.0.1:{}", self.port)
    }

    /// The server's process id.
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(|(c, _)| c.id())
    }

    /// Stops the server (SIGTERM, then SIGKILL after 5 s).
    pub fn stop(&mut self) {
        let Some((mut child, _registered)) = self.child.take() else {
            return;
        };
        let _ = Command::new("kill")
            .args(["-TERM", &child.id().to_string()])
            .status();
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        let _ = child.wait();
    }
}

impl Drop for SimServer {
    fn drop(&mut self) {
        self.stop();
    }
}

/// How long a client must stall for franka-sim's communication-constraints reflex, given the
/// rate `loop_hz` at which the server has been pacing it: 40 of its cycles (it aborts after 20
/// missed ones, counted in its own cycles), at least 50 ms, at most 800 ms. On a loaded machine
/// franka-sim runs slower than real time (~320-400 Hz with one core busy), where a fixed 50 ms
/// is only ~16 of its cycles: too few for the reflex.
#[must_use]
pub fn reflex_stall(loop_hz: f64) -> Duration {
    Duration::from_secs_f64((40.0 / loop_hz.max(50.0)).clamp(0.05, 0.8))
}

#[cfg(test)]
mod tests {
    use super::reflex_stall;
    use std::time::Duration;

    #[test]
    fn the_reflex_stall_covers_40_server_cycles_within_its_bounds() {
        let ms = |hz| reflex_stall(hz).as_secs_f64() * 1e3;
        // Real time (1 kHz) and faster: the 50 ms floor (50 cycles at 1 kHz).
        assert!((ms(1000.0) - 50.0).abs() < 1e-9);
        assert!((ms(2000.0) - 50.0).abs() < 1e-9);
        // A loaded machine: 40 of the server's cycles (to the nanosecond of a Duration).
        for hz in [320.0, 400.0, 600.0] {
            assert!((ms(hz) * hz / 1e3 - 40.0).abs() < 1e-6, "{hz} Hz");
        }
        // A stalled or absurd rate: bounded.
        assert_eq!(reflex_stall(0.0), Duration::from_millis(800));
        assert_eq!(reflex_stall(f64::NAN), Duration::from_millis(800));
    }
}
