//! Who may command, end to end with the real binaries: osifd refuses to start
//! when iceoryx2's root directory could be changed by another user, says why and how to fix it,
//! and creates nothing there; with a safe root it starts. The `osif` CLI run by a user without
//! access to the root explains the permission failure instead of crashing.
//!
//! Each case runs in a private mount namespace (`unshare -m`) with a fresh tmpfs mounted over
//! /tmp/iceoryx2, so the real directory, and the daemons of other tests, are never touched.
//! Creating the namespace needs root: as another user the test says so and passes (the check
//! itself is unit-tested in `msgs/src/ipc/access.rs`).

mod common;

use common::*;
use osif_testkit::paths::repo;
use osif_testkit::{Watchdog, unique_prefix};
use std::path::Path;
use std::process::{Command, Output};

/// iceoryx2's root on Linux (`osif_msgs::ipc::access::ipc_root()`).
const ROOT: &str = "/tmp/iceoryx2";

/// Runs `program args` for at most `seconds` (then SIGTERM) in a private mount namespace
/// whose iceoryx2 root is a fresh, empty tmpfs prepared by the shell commands `setup`; prints
/// the root's contents afterwards under "== root after ==". `None` when no namespace can be made.
fn isolated(setup: &str, seconds: u32, program: &Path, args: &[&str]) -> Option<Output> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: a private mount namespace needs root");
        return None;
    }
    let script = format!(
        "set -e; mkdir -p -m 0750 {ROOT}; mount -t tmpfs -o mode=0750 osif-test {ROOT}; {setup}; \
         set +e; timeout -s TERM {seconds} \"$@\"; rc=$?; echo '== root after =='; \
         ls -A {ROOT}; exit $rc"
    );
    let out = Command::new("unshare")
        .current_dir(repo())
        .args(["-m", "--propagation", "private", "sh", "-c", &script, "sh"])
        .arg(program)
        .args(args)
        .output()
        .expect("unshare (util-linux)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("== root after =="),
        "the namespace setup failed: {}{}",
        stdout,
        String::from_utf8_lossy(&out.stderr)
    );
    Some(out)
}

/// What the program left in the root.
fn root_after(out: &Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout);
    stdout
        .split("== root after ==")
        .nth(1)
        .unwrap_or("")
        .trim()
        .to_string()
}

/// osifd on the simulated Panda in that namespace; its stderr as text.
fn run_osifd(setup: &str, seconds: u32) -> Option<(Output, String)> {
    let prefix = unique_prefix("who-may-command");
    let args = [
        "--hal",
        "sim",
        "--scenario",
        "config/scenarios/probe-10n.toml",
        "--clock",
        "lockstep",
        "--speed",
        "1",
        "--prefix",
        &prefix,
    ];
    let out = isolated(
        setup,
        seconds,
        Path::new(env!("CARGO_BIN_EXE_osifd")),
        &args,
    )?;
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    Some((out, stderr))
}

#[test]
fn osifd_refuses_a_root_that_others_can_write_and_creates_nothing() {
    let _w = Watchdog::arm(
        "osifd_refuses_a_root_that_others_can_write_and_creates_nothing",
        std::time::Duration::from_secs(120),
    );
    let Some((out, stderr)) = run_osifd(&format!("chmod 0777 {ROOT}"), 10) else {
        return;
    };
    assert_eq!(out.status.code(), Some(1), "exit status; stderr:\n{stderr}");
    assert!(
        stderr.contains("is writable by other users (mode 0777)"),
        "{stderr}"
    );
    assert!(stderr.contains(&format!("chmod go-w {ROOT}")), "{stderr}");
    assert_eq!(root_after(&out), "", "osifd created files before refusing");
}

#[test]
fn osifd_refuses_a_root_owned_by_another_user_and_creates_nothing() {
    let _w = Watchdog::arm(
        "osifd_refuses_a_root_owned_by_another_user_and_creates_nothing",
        std::time::Duration::from_secs(120),
    );
    let Some((out, stderr)) = run_osifd(&format!("chown 65534:65534 {ROOT}"), 10) else {
        return;
    };
    assert_eq!(out.status.code(), Some(1), "exit status; stderr:\n{stderr}");
    assert!(
        stderr.contains("is owned by uid 65534, not by osifd's user (uid 0)"),
        "{stderr}"
    );
    assert_eq!(root_after(&out), "", "osifd created files before refusing");
}

#[test]
fn osifd_starts_with_a_root_only_its_user_can_write() {
    // The control: the same namespace with a safe root (0750, osifd's user) serves until
    // stopped, so the refusals above are the modes' doing, not the namespace's.
    let _w = Watchdog::arm(
        "osifd_starts_with_a_root_only_its_user_can_write",
        std::time::Duration::from_secs(120),
    );
    let Some((out, stderr)) = run_osifd(":", 3) else {
        return;
    };
    assert_eq!(
        out.status.code(),
        Some(124),
        "osifd should still run when stopped; stderr:\n{stderr}"
    );
    assert!(!stderr.contains("iceoryx2 root"), "{stderr}");
    let left = root_after(&out);
    assert!(left.contains("nodes"), "no node files: {left:?}");
}

#[test]
fn the_cli_explains_a_permission_failure() {
    // `osif status` as an unprivileged user (nobody) against osifd's root (0700, root's). The
    // binary is copied to a private tmpfs first: the build directory may not be reachable by
    // nobody (a clone under /root).
    let _w = Watchdog::arm(
        "the_cli_explains_a_permission_failure",
        std::time::Duration::from_secs(120),
    );
    let osif = osif_bin();
    let setup = format!(
        "chmod 0700 {ROOT}; mkdir -p /mnt; mount -t tmpfs -o mode=0755 osif-bin /mnt; \
         cp '{}' /mnt/osif; chmod 0755 /mnt/osif",
        osif.display()
    );
    let Some(out) = isolated(
        &setup,
        10,
        Path::new("setpriv"),
        &[
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            "/mnt/osif",
            "status",
        ],
    ) else {
        return;
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.code(), Some(1), "exit status; stderr:\n{stderr}");
    assert!(
        stderr.contains("belong to the Unix user osifd runs as"),
        "no explanation: {stderr}"
    );
}
