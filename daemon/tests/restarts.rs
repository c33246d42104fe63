//! Process faults: osifd killed with SIGKILL under load (a probe running under a
//! client's lease, the client streaming state) and restarted 20 times comes up every time (its
//! start-up removes what the dead daemon left in shared memory), no stale iceoryx2 resources
//! accumulate, and a client sees the restart (a new `daemon_instance_id`) and is served by the
//! new daemon (its lease request accepted, its probe started). (The `osif` CLI's side of a
//! restart: `cli_end_to_end.rs`; not here, where a second daemon would disturb the count.)

mod common;

use common::*;
use osif_msgs::*;
use osif_testkit::{Watchdog, unique_prefix};
use std::time::{Duration, Instant};

/// iceoryx2's resources on this machine: shared-memory segments (`/dev/shm/iox2_*`) and the
/// files under its root directory (`/tmp/iceoryx2`: nodes, services).
fn iceoryx2_resources() -> usize {
    fn files(dir: &std::path::Path) -> usize {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return 0;
        };
        entries
            .flatten()
            .map(|e| {
                let p = e.path();
                if p.is_dir() { files(&p) } else { 1 }
            })
            .sum()
    }
    let shm = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with("iox2_"))
                .count()
        })
        .unwrap_or(0);
    shm + files(std::path::Path::new("/tmp/iceoryx2"))
}

/// Starts a probe under `c`'s lease and follows the state stream until the approach runs.
fn start_probe_under_load(c: &mut RawClient, what: &str) {
    if c.token == 0 {
        assert!(
            c.simple(CommandKind::AcquireLease).unwrap().accepted,
            "{what}"
        );
    }
    let r = c
        .command(CommandKind::StartProbe, probe_params(10.0, 20.0))
        .unwrap();
    assert!(r.accepted, "{what}: probe refused: {r:?}");
    let start = Instant::now();
    loop {
        let mut approaching = false;
        c.drain(|s| approaching |= s.task_phase == TaskPhaseCode::Approach.as_u32());
        if approaching {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{what}: the probe does not reach its approach"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn twenty_sigkill_restarts_leave_no_stale_shared_memory() {
    let _w = Watchdog::arm(
        "twenty_sigkill_restarts_leave_no_stale_shared_memory",
        Duration::from_secs(300),
    );
    let prefix = unique_prefix("restarts");
    let mut d = Daemon::start(&prefix, "probe-10n", 1.0);
    let mut c = RawClient::connect(&prefix, 51);
    let mut last = c.wait_for_state(Duration::from_secs(30)).unwrap();
    start_probe_under_load(&mut c, "the first daemon");
    let baseline = iceoryx2_resources();
    let mut counts = Vec::new();
    for i in 0..20u64 {
        d.kill9();
        drop(c);
        d = Daemon::start(&prefix, "probe-10n", 1.0);
        c = RawClient::connect(&prefix, 52 + i);
        let start = Instant::now();
        let s = loop {
            let s = c.wait_for_state(Duration::from_secs(30)).unwrap();
            if s.daemon_instance_id != last.daemon_instance_id {
                break s;
            }
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "restart {i}: the new daemon publishes"
            );
            std::thread::sleep(Duration::from_millis(5));
        };
        // The client tells the restart from the instance id, and the new daemon serves it.
        let r = c.simple(CommandKind::AcquireLease).unwrap();
        assert!(r.accepted, "restart {i}: {r:?}");
        assert_eq!(r.daemon_instance_id, s.daemon_instance_id);
        // The next SIGKILL hits it mid-probe.
        start_probe_under_load(&mut c, &format!("restart {i}"));
        last = s;
        counts.push(iceoryx2_resources());
    }
    eprintln!("iceoryx2 resources: {baseline} with the first daemon, then {counts:?}");
    // The count is machine-wide: another process's daemon (a parallel test run, a developer's
    // osifd) adds its resources while it runs. A leak grows with every restart, so the least
    // count over the last five restarts would be above the baseline; another process's
    // transient resources are not in every one of them.
    let settled = *counts[counts.len() - 5..].iter().min().unwrap();
    assert!(
        settled <= baseline,
        "stale iceoryx2 resources accumulate over restarts: {baseline} -> {counts:?}"
    );
    assert_eq!(d.terminate(), Some(0));
}
