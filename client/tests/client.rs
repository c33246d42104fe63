//! The client against a fake daemon (tests/common): the task paths, refusals, aborts, a
//! missing daemon, a daemon restart, recording and plotting. Each test has a watchdog and
//! services under its own prefix.

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use common::{FakeDaemon, Publishing, Script, watchdog};
use osif_client::csv::{CsvWriter, RecordEnd, RecordLimits, header, read_rows, record};
use osif_client::metrics::task_metrics;
use osif_client::{Client, Error, TaskRequest, exit, run_task};
use osif_msgs::*;
use osif_testkit::states::synthetic_probe_states;
use osif_testkit::unique_prefix;

fn probe_params() -> TaskParamsV2 {
    TaskParamsV2 {
        f_imp_max: 10.0,
        f_ref: 30.0,
        hold_s: 2.0,
        max_travel_m: 0.1,
        timeout_s: 60.0,
        depth_m: 0.0,
        ..TaskParamsV2::base_down()
    }
}

fn temp_path(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("osif-client-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn a_probe_that_completes_returns_its_summary_and_releases_the_lease() {
    let _w = watchdog("a_probe_that_completes_returns_its_summary_and_releases_the_lease");
    let fake = FakeDaemon::start(
        &unique_prefix("complete"),
        Publishing::Continuous(Script::Complete),
    );
    let mut client = Client::connect_with_prefix(&fake.prefix).unwrap();
    let mut phases = Vec::new();
    let summary = run_task(&mut client, &TaskRequest::probe(probe_params()), |_, p| {
        if p.started && phases.last() != Some(&p.phase_code) {
            phases.push(p.phase_code);
        }
        Ok(())
    })
    .unwrap();
    assert_eq!(summary.outcome, Some(TaskOutcomeCode::Completed));
    assert_eq!(summary.task, TaskId::Probe);
    assert!((summary.peak_f_hat - 30.0).abs() < 1e-9, "{summary:?}");
    assert_eq!(summary.switches, 1);
    assert!(summary.lease_released);
    assert!(summary.renewals >= 3, "{summary:?}");
    assert!(summary.max_travel_mm > 5.0, "{summary:?}");
    let expected: Vec<u32> = [
        TaskPhaseCode::Tare,
        TaskPhaseCode::Approach,
        TaskPhaseCode::Contact,
        TaskPhaseCode::Hold,
        TaskPhaseCode::Retract,
        TaskPhaseCode::Finished,
    ]
    .iter()
    .map(|p| p.as_u32())
    .collect();
    assert_eq!(phases, expected);
    assert_eq!(client.lease(), None);
    drop(client);
    let report = fake.finish();
    assert!(!report.lease_expired_in_task, "the keeper renewed in time");
    assert_eq!(report.count(CommandKind::AcquireLease), 1);
    assert_eq!(report.count(CommandKind::StartProbe), 1);
    assert_eq!(report.count(CommandKind::ReleaseLease), 1);
    assert!(report.count(CommandKind::RenewLease) >= 3);
    // every lease-bound command carried the granted token
    for (kind, token) in &report.commands {
        if matches!(
            kind,
            Some(CommandKind::RenewLease | CommandKind::StartProbe)
        ) {
            assert_ne!(*token, 0);
        }
    }
}

/// A consumer slower than the daemon's publishing (here 3 ms per sample against ~1 kHz, as a
/// debug build following a lockstep daemon at full speed) never finds the subscriber empty: the
/// task loop must still get back to renewing the lease.
#[test]
fn a_consumer_slower_than_the_daemon_still_keeps_its_lease() {
    let _w = watchdog("a_consumer_slower_than_the_daemon_still_keeps_its_lease");
    let fake = FakeDaemon::start(
        &unique_prefix("slow-consumer"),
        Publishing::Continuous(Script::Complete),
    );
    let mut client = Client::connect_with_prefix(&fake.prefix).unwrap();
    let summary = run_task(&mut client, &TaskRequest::probe(probe_params()), |_, _| {
        std::thread::sleep(Duration::from_millis(3));
        Ok(())
    })
    .unwrap();
    assert_eq!(summary.outcome, Some(TaskOutcomeCode::Completed));
    assert!(summary.lease_released, "{summary:?}");
    assert!(summary.gaps > 0, "the consumer fell behind: {summary:?}");
    drop(client);
    let report = fake.finish();
    assert!(!report.lease_expired_in_task, "the lease expired mid-task");
}

#[test]
fn a_refused_start_names_the_reason_and_the_field() {
    let _w = watchdog("a_refused_start_names_the_reason_and_the_field");
    let fake = FakeDaemon::start(
        &unique_prefix("refused"),
        Publishing::Continuous(Script::Complete),
    );
    let mut client = Client::connect_with_prefix(&fake.prefix).unwrap();
    let params = TaskParamsV2 {
        f_ref: 100.0,
        ..probe_params()
    };
    let err = run_task(&mut client, &TaskRequest::probe(params), |_, _| Ok(())).unwrap_err();
    match &err {
        Error::Refused {
            command,
            reason,
            field,
        } => {
            assert_eq!(*command, CommandKind::StartProbe);
            assert_eq!(*reason, RefusalReason::OutOfRange);
            assert_eq!(*field, FieldId::FRef);
        }
        other => panic!("expected Refused, got {other:?}"),
    }
    assert_eq!(err.exit_code(), exit::REFUSED);
    let text = err.to_string();
    assert!(
        text.contains("out-of-range") && text.contains("f-ref"),
        "{text}"
    );
    drop(client);
    let report = fake.finish();
    assert_eq!(
        report.count(CommandKind::ReleaseLease),
        1,
        "the lease is given back after a refusal"
    );
}

#[test]
fn an_aborted_probe_reports_its_reason_text() {
    let _w = watchdog("an_aborted_probe_reports_its_reason_text");
    let fake = FakeDaemon::start(
        &unique_prefix("aborted"),
        Publishing::Continuous(Script::NoContact),
    );
    let mut client = Client::connect_with_prefix(&fake.prefix).unwrap();
    let err = run_task(&mut client, &TaskRequest::probe(probe_params()), |_, _| {
        Ok(())
    })
    .unwrap_err();
    match &err {
        Error::Aborted { outcome, summary } => {
            assert_eq!(*outcome, TaskOutcomeCode::NoContact);
            assert_eq!(summary.outcome, Some(TaskOutcomeCode::NoContact));
            assert!(summary.lease_released);
        }
        other => panic!("expected Aborted, got {other:?}"),
    }
    assert_eq!(err.exit_code(), exit::ABORTED);
    assert!(
        err.to_string().contains("no contact within max travel"),
        "{err}"
    );
}

#[test]
fn a_missing_daemon_is_reported_at_once() {
    let _w = watchdog("a_missing_daemon_is_reported_at_once");
    let start = Instant::now();
    let err = Client::connect_with_prefix(&unique_prefix("nobody")).unwrap_err();
    assert!(matches!(err, Error::NoDaemon(_)), "{err:?}");
    assert_eq!(err.exit_code(), exit::NO_DAEMON);
    assert!(
        start.elapsed() < osif_client::COMMAND_REPLY_TIMEOUT,
        "{:?}",
        start.elapsed()
    );
}

#[test]
fn a_command_service_without_a_server_is_no_daemon_at_once() {
    let _w = watchdog("a_command_service_without_a_server_is_no_daemon_at_once");
    // a daemon that died and left its service behind: the fake stops, a client keeps the
    // service alive, a second client connects
    let fake = FakeDaemon::start(
        &unique_prefix("no-server"),
        Publishing::Continuous(Script::Complete),
    );
    let keeper = Client::connect_with_prefix(&fake.prefix).unwrap();
    drop(fake);
    let mut client = Client::connect_with_prefix(keeper.names().prefix()).unwrap();
    let start = Instant::now();
    let err = client.status().unwrap_err();
    assert!(matches!(err, Error::NoDaemon(_)), "{err:?}");
    assert!(
        start.elapsed() < osif_client::COMMAND_REPLY_TIMEOUT,
        "{:?}",
        start.elapsed()
    );
}

#[test]
fn a_daemon_restart_during_a_task_is_reported() {
    let _w = watchdog("a_daemon_restart_during_a_task_is_reported");
    let fake = FakeDaemon::start(
        &unique_prefix("restart"),
        Publishing::Continuous(Script::RestartMidTask),
    );
    let mut client = Client::connect_with_prefix(&fake.prefix).unwrap();
    let err = run_task(&mut client, &TaskRequest::probe(probe_params()), |_, _| {
        Ok(())
    })
    .unwrap_err();
    assert!(matches!(err, Error::DaemonRestarted { .. }), "{err:?}");
    assert_eq!(err.exit_code(), exit::DAEMON_LOST);
}

#[test]
fn stop_and_hold_are_accepted_without_a_lease_and_status_answers() {
    let _w = watchdog("stop_and_hold_are_accepted_without_a_lease_and_status_answers");
    let fake = FakeDaemon::start(
        &unique_prefix("stop-hold"),
        Publishing::Continuous(Script::Complete),
    );
    let mut client = Client::connect_with_prefix(&fake.prefix).unwrap();
    assert!(client.stop().unwrap().accepted);
    assert!(client.hold().unwrap().accepted);
    let (reply, state) = client.snapshot().unwrap();
    assert_eq!(reply.daemon_instance_id, state.daemon_instance_id);
    assert_eq!(state.robot_state(), Ok(RobotStateCode::Holding));
    // recover needs the lease: refused without, accepted with
    let err = client.recover().unwrap_err();
    assert!(matches!(
        err,
        Error::Refused {
            reason: RefusalReason::NoLease,
            ..
        }
    ));
    client.acquire_lease().unwrap();
    assert!(client.recover().unwrap().accepted);
    client.release_lease().unwrap();
    drop(client);
    let report = fake.finish();
    let tokens: Vec<u64> = report
        .commands
        .iter()
        .filter(|(k, _)| matches!(k, Some(CommandKind::Stop | CommandKind::Hold)))
        .map(|(_, t)| *t)
        .collect();
    assert_eq!(tokens, vec![0, 0]);
}

#[test]
fn the_recording_has_the_header_and_one_row_per_published_sample() {
    let _w = watchdog("the_recording_has_the_header_and_one_row_per_published_sample");
    const N: u64 = 300;
    let go = Arc::new(AtomicBool::new(false));
    let ack = Arc::new(AtomicU64::new(0));
    let fake = FakeDaemon::start(
        &unique_prefix("record"),
        Publishing::FlowControlled {
            count: N,
            go: Arc::clone(&go),
            ack: Arc::clone(&ack),
        },
    );
    let mut client = Client::connect_with_prefix(&fake.prefix).unwrap();
    let mut stream = client.state_stream().unwrap();
    let path = temp_path("record.csv");
    let mut csv = CsvWriter::create(&path).unwrap();
    go.store(true, Ordering::Relaxed);
    let limits = RecordLimits {
        seconds: None,
        samples: Some(N),
    };
    let summary = record(&mut client, &mut stream, &mut csv, limits, |s| {
        ack.store(s.seq + 1, Ordering::Relaxed);
    })
    .unwrap();
    csv.finish().unwrap();
    assert_eq!(summary.end, RecordEnd::Samples);
    assert_eq!(summary.rows, N);
    assert_eq!((summary.gaps, summary.lost), (0, 0));
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap();
    assert_eq!(head, header(true));
    assert!(head.starts_with("time_s,"));
    for col in [
        "f_hat_n",
        "alpha",
        "mode",
        "k_t_n_per_m",
        "f_true_z_n",
        "tcp_z_m",
    ] {
        assert!(head.split(',').any(|c| c == col), "{col} in {head}");
    }
    let width = head.split(',').count();
    let seqs: Vec<u64> = lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), width, "{l}");
            cells[1].parse().unwrap()
        })
        .collect();
    assert_eq!(
        seqs,
        (0..N).collect::<Vec<_>>(),
        "every sample once, in order"
    );
    let rows = read_rows(&path).unwrap();
    assert_eq!(rows.len() as u64, N);
    assert!(rows.iter().all(|r| r.f_true.is_some()));
    assert!(rows.windows(2).all(|w| w[1].time_s > w[0].time_s));
    drop(client);
    assert_eq!(fake.finish().published, N);
}

#[test]
fn the_metrics_measure_the_impact_transient_the_lag_and_the_force_error_from_the_truth() {
    let rows: Vec<_> = synthetic_probe_states()
        .iter()
        .map(osif_client::csv::row_of)
        .collect();
    let m = task_metrics(&rows, 10.0, 30.0);
    // Contact (true force > 0.1 N) at 0.501 s; the 200 N/s ramp reaches 10.2 N 50 ms later,
    // after the switch to force mode at 0.52 s (a window ending at the switch would say 4 N).
    assert!((m.impact_peak_n.unwrap() - 10.2).abs() < 1e-6, "{m:?}");
    assert!((m.impact_ratio.unwrap() - 1.02).abs() < 1e-6, "{m:?}");
    assert!((m.max_force_n.unwrap() - 30.0).abs() < 1e-9);
    // The estimate is the truth plus 0.1 N, no lag.
    assert_eq!(m.estimate_lag_s, Some(0.0));
    // 0.5 N at 0.5025 s (sample 503), force mode at 0.520 s.
    let c = m.contact_to_force_mode_s.unwrap();
    assert!((c - 0.017).abs() < 1e-9, "{c}");
    assert_eq!(m.false_switches, 0);
    // the last second of hold sits at 30 N
    assert!(m.final_force_error_n.unwrap() < 1e-9, "{m:?}");
    assert!(m.error_is_true);
    assert_eq!(m.switches, 1);
}

#[test]
fn every_error_has_its_documented_exit_code() {
    use osif_client::task::TaskSummary;
    let summary = || {
        Box::new(TaskSummary {
            task: TaskId::Probe,
            outcome_code: 0,
            outcome: None,
            fault_code: 7,
            peak_f_hat: 0.0,
            final_f_hat: 0.0,
            switches: 0,
            duration_s: 0.0,
            max_travel_mm: 0.0,
            samples: 0,
            gaps: 0,
            lost: 0,
            renewals: 0,
            lease_released: true,
        })
    };
    let fault = Error::Fault {
        fault_code: 22,
        summary: summary(),
    };
    assert_eq!(fault.exit_code(), 5);
    assert!(
        fault.to_string().contains("joint-position-limit (joint 3)"),
        "{fault}"
    );
    assert_eq!(
        Error::Timeout {
            waited_s: 70.0,
            timeout_s: 60.0
        }
        .exit_code(),
        6
    );
    assert_eq!(Error::DaemonLost("x".into()).exit_code(), 8);
    assert_eq!(
        Error::LeaseLost(RefusalReason::BadLeaseToken).exit_code(),
        8
    );
    assert_eq!(Error::Interrupted.exit_code(), 130);
    assert_eq!(Error::Plot("x".into()).exit_code(), 1);
    let _ = Duration::ZERO;
}

#[test]
fn a_malformed_csv_names_the_file_and_the_line() {
    let _w = watchdog("a_malformed_csv_names_the_file_and_the_line");
    let path = temp_path("bad.csv");
    let mut csv = CsvWriter::create(&path).unwrap();
    for s in synthetic_probe_states().iter().take(3) {
        csv.write_state(s).unwrap();
    }
    csv.finish().unwrap();
    let mut text = std::fs::read_to_string(&path).unwrap();
    text.push_str("1.0,2,3\n");
    std::fs::write(&path, text).unwrap();
    let err = read_rows(&path).unwrap_err();
    match &err {
        Error::Csv { line, .. } => assert_eq!(*line, 5),
        other => panic!("expected Csv, got {other:?}"),
    }
    assert_eq!(err.exit_code(), exit::OTHER);
    let missing = read_rows(&temp_path("does-not-exist.csv")).unwrap_err();
    assert!(matches!(missing, Error::Io { .. }), "{missing:?}");
}
