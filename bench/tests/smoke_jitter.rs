//! Smoke runs of `jitter` and `ipc-latency` (`--seconds 1`): the JSON carries every
//! documented key with the right type (null allowed for cyclictest's figures when it is not
//! installed). Structure only, never speed. Each run has a watchdog.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("osif-smoke-{}-{name}", std::process::id()))
}

/// Runs `exe args`, killing it after `limit`; panics on failure; returns the JSON written.
fn run_with_watchdog(exe: &str, args: &[&str], json: &Path, limit: Duration) -> Value {
    let mut child = Command::new(exe)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{exe} {args:?} did not finish within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut stdout = String::new();
    if let Some(mut out) = child.stdout.take() {
        use std::io::Read;
        let _ = out.read_to_string(&mut stdout);
    }
    assert!(
        status.success(),
        "{exe} {args:?} failed: {status}\n{stdout}"
    );
    let text = std::fs::read_to_string(json).unwrap();
    let _ = std::fs::remove_file(json);
    serde_json::from_str(&text).unwrap()
}

fn get<'a>(v: &'a Value, path: &str) -> &'a Value {
    let mut cur = v;
    for k in path.split('.') {
        let next = match k.parse::<usize>() {
            Ok(i) => cur.get(i),
            Err(_) => cur.get(k),
        };
        cur = next.unwrap_or_else(|| panic!("missing key `{path}` (at `{k}`) in {v:#}"));
    }
    cur
}

fn number(v: &Value, path: &str) {
    assert!(get(v, path).is_number(), "`{path}` is not a number");
}

fn number_or_null(v: &Value, path: &str) {
    let x = get(v, path);
    assert!(
        x.is_number() || x.is_null(),
        "`{path}` is neither a number nor null"
    );
}

fn boolean(v: &Value, path: &str) {
    assert!(get(v, path).is_boolean(), "`{path}` is not a bool");
}

#[test]
fn jitter_json_has_every_documented_key() {
    let json = tmp("jitter.json");
    let v = run_with_watchdog(
        env!("CARGO_BIN_EXE_jitter"),
        &[
            "--seconds",
            "1",
            "--clients",
            "1",
            "--json",
            json.to_str().unwrap(),
        ],
        &json,
        Duration::from_secs(40),
    );
    for k in ["min", "p50", "p99", "p999", "max"] {
        number(&v, &format!("osifd.wake_latency_us.{k}"));
        number_or_null(&v, &format!("cyclictest.wake_latency_us.{k}"));
    }
    for k in ["p50", "p99", "p999", "max"] {
        number(&v, &format!("osifd.compute_us.{k}"));
    }
    for k in [
        "osifd.cycles",
        "osifd.missed_deadlines",
        "osifd.longest_miss_run",
        "osifd.worst_success_rate_100",
        "osifd.wake_over_1ms",
        "osifd.states_published",
        "osifd.states_dropped",
        "seconds",
        "clients",
        "period_us",
        "priority",
    ] {
        number(&v, k);
    }
    for k in [
        "cyclictest.over_1ms",
        "cyclictest.periods_skipped",
        "cyclictest.samples",
        "ratio_p50",
        "ratio_p99",
        "ratio_p999",
    ] {
        number_or_null(&v, k);
    }
    boolean(&v, "realtime");
    boolean(&v, "load");
    boolean(&v, "cyclictest.available");
    let lower_bound = get(&v, "cyclictest.periods_skipped_lower_bound");
    assert!(lower_bound.is_boolean() || lower_bound.is_null());
    assert!(get(&v, "date").is_string());
    // Without --isolate nothing was moved, and the report says so.
    assert!(get(&v, "isolation").is_null());
    assert_eq!(get(&v, "seconds"), 1);
    assert_eq!(get(&v, "osifd.cycles"), 1000);
    assert_eq!(get(&v, "clients"), 1);
    assert_eq!(get(&v, "client_reports").as_array().unwrap().len(), 1);
    number(&v, "client_reports.0.connects");
    if get(&v, "cyclictest.available") == true {
        number(&v, "cyclictest.wake_latency_us.p50");
        number(&v, "ratio_p50");
    }
}

#[test]
fn ipc_latency_json_has_every_documented_key() {
    let json = tmp("ipc.json");
    let v = run_with_watchdog(
        env!("CARGO_BIN_EXE_ipc-latency"),
        &["--seconds", "1", "--json", json.to_str().unwrap()],
        &json,
        Duration::from_secs(40),
    );
    for k in ["seconds", "cycles", "missed_deadlines"] {
        number(&v, k);
    }
    boolean(&v, "realtime");
    assert!(get(&v, "date").is_string());
    number(&v, "setpoint.samples");
    for s in [
        "latency_cycles",
        "latency_us",
        "service_pickup_us",
        "queue_to_rt_us",
    ] {
        for k in ["p50", "p99", "max"] {
            number_or_null(&v, &format!("setpoint.{s}.{k}"));
        }
    }
    for n in [0, 1, 4] {
        for side in ["rt_ring_push_us", "iceoryx2_publish_us"] {
            for k in ["p50", "p99", "max", "samples"] {
                number(&v, &format!("state_publish.{side}.subscribers_{n}.{k}"));
            }
        }
    }
    for k in [
        "round_trip_us.p50",
        "round_trip_us.p99",
        "one_way_us.p50",
        "one_way_us.p99",
    ] {
        number(&v, &format!("pingpong.{k}"));
    }
    number(&v, "pingpong.round_trips");
    number(&v, "pingpong.payload_bytes");
}
