//! The RT core kept for the RT thread (`docs/rt-tuning.md`): `[rt] isolate-non-rt` moves the
//! non-RT threads off the RT core and leaves the RT thread on it, and `--timing-report` writes
//! the loop's timing (with `[rt] spin-us`, the early wake-ups too) for the `jitter` benchmark.

mod common;

use common::*;
use osif_rt::timing::TimingStats;
use osif_testkit::{Watchdog, unique_prefix};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The cores the calling thread may use (`/proc/thread-self/status`).
fn allowed(status: &str) -> Vec<usize> {
    let list = status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .unwrap_or("")
        .trim()
        .to_string();
    let mut cores = Vec::new();
    for part in list.split(',').filter(|p| !p.is_empty()) {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        cores.extend(a.parse::<usize>().unwrap()..=b.parse::<usize>().unwrap());
    }
    cores
}

/// Each thread of `pid`: (name, allowed cores).
fn threads(pid: u32) -> Vec<(String, Vec<usize>)> {
    let mut out = Vec::new();
    for t in std::fs::read_dir(format!("/proc/{pid}/task"))
        .unwrap()
        .flatten()
    {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        let status = std::fs::read_to_string(t.path().join("status")).unwrap_or_default();
        out.push((comm.trim().to_string(), allowed(&status)));
    }
    out
}

/// `pid`'s threads once `settled` holds for them (the RT thread pins itself, and the non-RT
/// threads are narrowed, a moment after they exist: under load the moment is long), or after
/// 60 s whatever they are (the assertions then say what is wrong).
fn once_settled(
    pid: u32,
    settled: impl Fn(&[(String, Vec<usize>)]) -> bool,
) -> Vec<(String, Vec<usize>)> {
    let start = Instant::now();
    loop {
        let t = threads(pid);
        let rt_exists = t.iter().any(|(n, _)| n == "osif-rt");
        if (rt_exists && settled(&t)) || start.elapsed() > Duration::from_secs(60) {
            return t;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn isolated_non_rt_threads_leave_the_rt_core_and_the_rt_thread_keeps_it() {
    let _w = Watchdog::arm(
        "isolated_non_rt_threads_leave_the_rt_core_and_the_rt_thread_keeps_it",
        Duration::from_secs(120),
    );
    let mine = allowed(&std::fs::read_to_string("/proc/thread-self/status").unwrap());
    if mine.len() < 2 {
        println!("SKIPPED: one core: nothing to isolate the RT thread from");
        return;
    }
    let rt_core = *mine.iter().max().unwrap();
    // Isolated: the RT thread alone on the last core, every other thread on the rest.
    let mut d = Daemon::start_with_config(
        &unique_prefix("iso"),
        "probe-10n",
        1.0,
        "[rt]\nisolate-non-rt = true\n",
    );
    let others: Vec<usize> = mine.iter().copied().filter(|&c| c != rt_core).collect();
    let t = once_settled(d.child.id(), |t| {
        t.iter().all(|(n, c)| {
            if n == "osif-rt" {
                c == &vec![rt_core]
            } else {
                c == &others
            }
        })
    });
    assert_eq!(d.terminate(), Some(0), "clean shutdown");
    let rt: Vec<_> = t.iter().filter(|(n, _)| n == "osif-rt").collect();
    assert_eq!(rt.len(), 1, "{t:?}");
    assert_eq!(rt[0].1, vec![rt_core], "{t:?}");
    for (name, cores) in t.iter().filter(|(n, _)| n != "osif-rt") {
        assert_eq!(cores, &others, "{name} in {t:?}");
    }
    // The default: the RT thread pinned, the others on every core the process may use.
    let mut d = Daemon::start(&unique_prefix("noiso"), "probe-10n", 1.0);
    let t = once_settled(d.child.id(), |t| {
        t.iter().any(|(n, c)| n == "osif-rt" && c == &vec![rt_core])
    });
    assert_eq!(d.terminate(), Some(0), "clean shutdown");
    for (name, cores) in &t {
        let expected = if name == "osif-rt" {
            vec![rt_core]
        } else {
            mine.clone()
        };
        assert_eq!(cores, &expected, "{name} in {t:?}");
    }
}

#[test]
fn the_timing_report_holds_every_cycle_and_the_early_wake_ups_of_a_spin_margin() {
    let _w = Watchdog::arm(
        "the_timing_report_holds_every_cycle_and_the_early_wake_ups_of_a_spin_margin",
        Duration::from_secs(120),
    );
    for spin_us in [0, 50] {
        let tag = format!("osif-test-{}-timing-{spin_us}", std::process::id());
        let dir = std::env::temp_dir();
        let config = dir.join(format!("{tag}.toml"));
        let report = dir.join(format!("{tag}.txt"));
        std::fs::write(&config, format!("[rt]\nspin-us = {spin_us}\n")).unwrap();
        let status = Command::new(env!("CARGO_BIN_EXE_osifd"))
            .arg("--config")
            .arg(&config)
            .args(["--clock", "nanosleep", "--cycles", "300", "--prefix"])
            .arg(unique_prefix("timing"))
            .arg("--timing-report")
            .arg(&report)
            .stdout(Stdio::null())
            .status()
            .unwrap();
        assert!(status.success(), "{status}");
        let t = TimingStats::from_report(&std::fs::read_to_string(&report).unwrap()).unwrap();
        let _ = std::fs::remove_file(&config);
        let _ = std::fs::remove_file(&report);
        assert_eq!(t.compute.count(), 300);
        assert_eq!(t.wake.count(), 300);
        // Every cycle's early wake-up is recorded with a margin, none without.
        let early = if spin_us > 0 { 300 } else { 0 };
        assert_eq!(t.spin_wake.count(), early, "spin-us = {spin_us}");
    }
}
