//! Starting and stopping `osifd` as a child process (for `osif demo`).

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use osif_client::Error;

/// A running `osifd` child. Dropping it terminates it (SIGTERM, then SIGKILL after 5 s).
#[derive(Debug)]
pub struct DaemonChild {
    child: Option<Child>,
    program: PathBuf,
}

/// Where `osif demo` looks for the daemon by default: `osifd` next to the running executable.
pub fn default_osifd_path() -> Result<PathBuf, Error> {
    std::env::current_exe()
        .map(|p| p.with_file_name("osifd"))
        .map_err(|e| Error::DaemonProcess(format!("cannot locate the current executable: {e}")))
}

impl DaemonChild {
    /// Starts `program` with `args`, its stdout and stderr (the daemon's log) appended to `log`
    /// when given, else inherited.
    pub fn spawn_logging(
        program: &Path,
        args: &[OsString],
        log: Option<&Path>,
    ) -> Result<Self, Error> {
        if !program.is_file() {
            return Err(Error::DaemonProcess(format!(
                "{} not found (build it with `cargo build -p osif-daemon`, or pass --osifd PATH)",
                program.display()
            )));
        }
        let mut cmd = Command::new(program);
        cmd.args(args).stdin(Stdio::null());
        if let Some(log) = log {
            let file = std::fs::File::create(log).map_err(|e| {
                Error::DaemonProcess(format!("cannot create {}: {e}", log.display()))
            })?;
            let err = file.try_clone().map_err(|e| {
                Error::DaemonProcess(format!("cannot create {}: {e}", log.display()))
            })?;
            cmd.stdout(file).stderr(err);
        }
        let child = cmd.spawn().map_err(|e| {
            Error::DaemonProcess(format!("cannot start {}: {e}", program.display()))
        })?;
        Ok(Self {
            child: Some(child),
            program: program.to_owned(),
        })
    }

    /// `Err` when the child has already exited (with its status).
    pub fn check_running(&mut self) -> Result<(), Error> {
        let Some(child) = self.child.as_mut() else {
            return Err(Error::DaemonProcess(
                "the daemon was already stopped".into(),
            ));
        };
        match child.try_wait() {
            Ok(None) => Ok(()),
            Ok(Some(status)) => Err(Error::DaemonProcess(format!(
                "{} exited early: {status}",
                self.program.display()
            ))),
            Err(e) => Err(Error::DaemonProcess(format!(
                "cannot watch the daemon: {e}"
            ))),
        }
    }

    /// Sends SIGTERM (through `kill -TERM <pid>`: the client has no libc) and waits up to
    /// `grace` for the exit; then SIGKILL. Returns the exit status.
    pub fn terminate(&mut self, grace: Duration) -> Result<ExitStatus, Error> {
        let Some(mut child) = self.child.take() else {
            return Err(Error::DaemonProcess(
                "the daemon was already stopped".into(),
            ));
        };
        if let Ok(Some(status)) = child.try_wait() {
            return Ok(status);
        }
        let sent = Command::new("kill")
            .arg("-TERM")
            .arg(child.id().to_string())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status();
        let start = Instant::now();
        if sent.is_ok_and(|s| s.success()) {
            while start.elapsed() < grace {
                match child.try_wait() {
                    Ok(Some(status)) => return Ok(status),
                    Ok(None) => std::thread::sleep(Duration::from_millis(10)),
                    Err(e) => return Err(Error::DaemonProcess(format!("wait: {e}"))),
                }
            }
        }
        let _ = child.kill();
        let status = child
            .wait()
            .map_err(|e| Error::DaemonProcess(format!("wait: {e}")))?;
        Err(Error::DaemonProcess(format!(
            "the daemon did not exit within {:.1} s of SIGTERM and was killed ({status})",
            grace.as_secs_f64()
        )))
    }
}

impl Drop for DaemonChild {
    fn drop(&mut self) {
        if self.child.is_some() {
            let _ = self.terminate(Duration::from_secs(5));
        }
    }
}
