//! A hung test must not hang the whole run: [`Watchdog::arm`] aborts the test process when the
//! test it guards outlives its limit, after killing the child processes registered with
//! [`kill_on_abort`] (an aborting process runs no destructors, so a spawned osifd or
//! franka-sim would otherwise outlive it). Dropping the watchdog disarms it, so a test binary
//! whose tests pass one after the other is never aborted for the time they took together.
//!
//! ```no_run
//! use std::time::Duration;
//! let _w = osif_testkit::Watchdog::arm("probe_completes", Duration::from_secs(60));
//! // … the test; `_w` lives to its end …
//! ```

use std::io::Write;
use std::process::Command;
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Child processes to kill before an abort.
static CHILDREN: Mutex<Vec<u32>> = Mutex::new(Vec::new());

/// Aborts the process unless dropped within its limit. Keep it alive for the whole test:
/// `let _w = Watchdog::arm(...)` (a bare `Watchdog::arm(...);` is dropped at once).
#[derive(Debug)]
#[must_use = "a watchdog is disarmed when dropped: bind it with `let _w = …`"]
pub struct Watchdog {
    disarmed: Arc<AtomicBool>,
    thread: std::thread::Thread,
}

impl Watchdog {
    /// Arms a watchdog for `test`: if it is still armed after `limit`, it prints
    /// `watchdog: <test> ran longer than <limit>; aborting` to the process's stderr (past
    /// libtest's capture), kills the registered child processes and aborts the process.
    pub fn arm(test: &str, limit: Duration) -> Self {
        let disarmed = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&disarmed);
        let test = test.to_owned();
        let handle = std::thread::Builder::new()
            .name(format!("watchdog {test}"))
            .spawn(move || {
                let start = Instant::now();
                while !flag.load(Ordering::Acquire) {
                    let elapsed = start.elapsed();
                    if elapsed >= limit {
                        expire(&test, limit);
                    }
                    std::thread::park_timeout(limit - elapsed);
                }
            })
            .expect("the watchdog thread starts");
        Self {
            disarmed,
            thread: handle.thread().clone(),
        }
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.disarmed.store(true, Ordering::Release);
        self.thread.unpark();
    }
}

fn expire(test: &str, limit: Duration) -> ! {
    let _ = std::io::stderr()
        .write_all(format!("\nwatchdog: {test} ran longer than {limit:?}; aborting\n").as_bytes());
    let pids = CHILDREN
        .lock()
        .map(|p| p.clone())
        .unwrap_or_else(|e| e.into_inner().clone());
    for pid in pids {
        let _ = Command::new("kill")
            .args(["-KILL", &pid.to_string()])
            .status();
    }
    std::process::abort();
}

/// Registers a child process for the watchdog to kill before it aborts; dropping the returned
/// guard removes it (do that when the child has been reaped).
pub fn kill_on_abort(pid: u32) -> KillOnAbort {
    lock().push(pid);
    KillOnAbort { pid }
}

fn lock() -> std::sync::MutexGuard<'static, Vec<u32>> {
    CHILDREN
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A child process the watchdog kills before it aborts (see [`kill_on_abort`]).
#[derive(Debug)]
pub struct KillOnAbort {
    pid: u32,
}

impl KillOnAbort {
    /// The registered process id.
    pub fn pid(&self) -> u32 {
        self.pid
    }
}

impl Drop for KillOnAbort {
    fn drop(&mut self) {
        let mut pids = lock();
        if let Some(i) = pids.iter().position(|&p| p == self.pid) {
            pids.swap_remove(i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Set in the child process of `a_hung_test_is_aborted_after_its_children_are_killed`.
    const CHILD: &str = "OSIF_TESTKIT_WATCHDOG_CHILD";

    #[test]
    fn a_dropped_watchdog_never_fires() {
        drop(Watchdog::arm(
            "a_dropped_watchdog",
            Duration::from_millis(100),
        ));
        // Past the limit: an armed watchdog would have aborted this process by now.
        std::thread::sleep(Duration::from_millis(300));
    }

    #[test]
    fn registered_children_are_forgotten_when_their_guard_drops() {
        let a = kill_on_abort(u32::MAX - 1);
        let b = kill_on_abort(u32::MAX - 2);
        assert!(lock().contains(&a.pid()) && lock().contains(&b.pid()));
        drop(a);
        assert!(!lock().contains(&(u32::MAX - 1)));
        assert!(lock().contains(&b.pid()));
        drop(b);
        assert!(!lock().contains(&(u32::MAX - 2)));
    }

    /// Whether process `pid` is gone (or a zombie nobody has reaped yet).
    fn gone(pid: &str) -> bool {
        match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
            Err(_) => true,
            Ok(stat) => stat
                .rsplit(')')
                .next()
                .is_some_and(|rest| matches!(rest.trim_start().chars().next(), Some('Z' | 'X'))),
        }
    }

    /// Runs itself as a child process that hangs: the child arms a short watchdog, registers a
    /// `sleep` process and sleeps; the watchdog must name the test, kill the sleeper and abort.
    #[test]
    fn a_hung_test_is_aborted_after_its_children_are_killed() {
        let name = "watchdog::tests::a_hung_test_is_aborted_after_its_children_are_killed";
        if std::env::var_os(CHILD).is_some() {
            let mut sleeper = Command::new("sleep").arg("30").spawn().unwrap();
            let _k = kill_on_abort(sleeper.id());
            let _ = std::io::stderr().write_all(format!("sleeper {}\n", sleeper.id()).as_bytes());
            let _w = Watchdog::arm("the hung child", Duration::from_millis(200));
            std::thread::sleep(Duration::from_secs(20));
            // Reached only when the watchdog failed to fire (the parent then fails).
            let _ = sleeper.kill();
            let _ = sleeper.wait();
            return;
        }
        let _w = Watchdog::arm(name, Duration::from_secs(60));
        let out = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", name, "--nocapture", "--test-threads=1"])
            .env(CHILD, "1")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(out.status.signal(), Some(6), "aborted (SIGABRT): {stderr}");
        assert!(
            stderr.contains("watchdog: the hung child ran longer than 200ms; aborting"),
            "{stderr}"
        );
        let pid = stderr
            .lines()
            .find_map(|l| l.strip_prefix("sleeper "))
            .expect("the child started its sleeper")
            .trim()
            .to_owned();
        let start = Instant::now();
        while !gone(&pid) && start.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(20));
        }
        assert!(
            gone(&pid),
            "the registered sleeper {pid} outlived the abort"
        );
    }
}
