//! Real iceoryx2 round trips in one process through the crate's own service openers
//! (`osif_msgs::ipc`, the QoS every osif process opens with): state over publish-subscribe, a
//! command and its reply over request-response, and a state event. Every wait is a bounded
//! loop (watchdog), and every service prefix is unique to this process and test.

use core::time::Duration;
use std::time::Instant;

use iceoryx2::prelude::*;
use osif_msgs::ipc;
use osif_msgs::*;

type TestResult = Result<(), Box<dyn core::error::Error>>;

const WATCHDOG: Duration = Duration::from_secs(5);

fn quiet() {
    set_log_level(LogLevel::Error);
}

/// A service prefix of this process and test only.
fn unique(test: &str) -> String {
    format!("osif-msgs-test/{}/{test}/", std::process::id())
}

/// Polls `f` until it yields a value or the watchdog expires.
fn poll<T>(
    what: &str,
    mut f: impl FnMut() -> Result<Option<T>, Box<dyn core::error::Error>>,
) -> Result<T, Box<dyn core::error::Error>> {
    let start = Instant::now();
    loop {
        if let Some(v) = f()? {
            return Ok(v);
        }
        if start.elapsed() > WATCHDOG {
            return Err(format!("watchdog: no {what} within {WATCHDOG:?}").into());
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn sample_state(seq: u64) -> StateV3 {
    let mut s = StateV3::new();
    s.seq = seq;
    s.daemon_instance_id = 0xDEAD_BEEF;
    s.time_s = seq as f64 * 1e-3;
    s.q = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    s.o_p_tcp = [0.3069, 0.0, 0.4869];
    s.f_ext_hat_o = [0.1, -0.2, -12.5, 0.01, 0.02, 0.0];
    s.f_hat = 12.5;
    s.alpha = 0.7;
    s.mode = ModeCode::Force.as_u32();
    s.robot_state = RobotStateCode::Running.as_u32();
    s.task_id = TaskId::Probe.as_u32();
    // Finite, so the sample compares equal to itself.
    s.z_c_latched = 0.4801;
    s.contact_point_o = [0.3069, 0.0, 0.4801];
    s.motion_progress = 0.0;
    s.tare_payload_kg = 0.0;
    s.has_ground_truth = true;
    s.f_ext_true_o = [0.0, 0.0, -12.4, 0.0, 0.0, 0.0];
    s.cycles = seq + 1;
    s
}

#[test]
fn state_round_trips_over_publish_subscribe() -> TestResult {
    quiet();
    let node = ipc::node("osif-msgs-test-state")?;
    let prefix = unique("state");
    let publisher = ipc::state_publisher(&node, &prefix)?;
    let subscriber = ipc::state_subscriber(&node, &prefix)?;
    let config = *ipc::state_service(&node, &prefix)?.static_config();
    assert_eq!(config.max_publishers(), STATE_MAX_PUBLISHERS);
    assert_eq!(config.max_subscribers(), STATE_MAX_SUBSCRIBERS);
    assert_eq!(config.history_size(), STATE_HISTORY_SIZE);
    assert_eq!(
        config.subscriber_max_buffer_size(),
        STATE_SUBSCRIBER_BUFFER_SIZE
    );
    assert_eq!(config.has_safe_overflow(), STATE_SAFE_OVERFLOW);

    // one sample: the daemon's publish (loan_uninit + write_payload + send), then receive
    let sent = sample_state(0);
    assert!(ipc::publish_state(&publisher, &sent));
    let got = poll("state sample", || {
        Ok(subscriber.receive()?.map(|s| *s.payload()))
    })?;
    assert_eq!(got, sent);
    assert_eq!(got.robot_state(), Ok(RobotStateCode::Running));
    assert_eq!(got.ground_truth(), Some(sent.f_ext_true_o));

    // more samples than the buffer holds: safe overflow keeps the newest, never blocks
    let n = 3 * STATE_SUBSCRIBER_BUFFER_SIZE as u64;
    for seq in 1..=n {
        publisher
            .loan_uninit()?
            .write_payload(sample_state(seq))
            .send()?;
    }
    let mut seqs = Vec::new();
    while let Some(s) = subscriber.receive()? {
        seqs.push(s.payload().seq);
    }
    let newest: Vec<u64> = (n + 1 - STATE_SUBSCRIBER_BUFFER_SIZE as u64..=n).collect();
    assert_eq!(seqs, newest);

    // a subscriber that joins late gets the latest sample from the history
    let late = ipc::state_subscriber(&node, &prefix)?;
    publisher
        .loan_uninit()?
        .write_payload(sample_state(n + 1))
        .send()?;
    let first = poll("history sample", || {
        Ok(late.receive()?.map(|s| s.payload().seq))
    })?;
    assert!(
        first == n || first == n + 1,
        "late subscriber got seq {first}"
    );
    Ok(())
}

#[test]
fn a_command_is_answered_over_request_response() -> TestResult {
    quiet();
    let node = ipc::node("osif-msgs-test-command")?;
    let prefix = unique("command");
    // the server must exist before the client sends, or the request reaches nobody
    let server = ipc::command_server(&node, &prefix)?;
    let client = ipc::command_client(&node, &prefix)?;
    let config = *ipc::command_service(&node, &prefix)?.static_config();
    assert_eq!(config.max_servers(), COMMAND_MAX_SERVERS);
    assert_eq!(config.max_clients(), COMMAND_MAX_CLIENTS);
    assert_eq!(
        config.max_active_requests_per_client(),
        COMMAND_MAX_ACTIVE_REQUESTS_PER_CLIENT
    );
    assert_eq!(
        config.does_support_fire_and_forget_requests(),
        COMMAND_FIRE_AND_FORGET
    );

    let daemon_id = 0x0123_4567_89AB_CDEF;
    let limits = TaskLimits::DEFAULT;
    // a daemon stand-in: validate, then answer
    let answer = |cmd: &CommandV2| -> ReplyV1 {
        match cmd.validate(&limits) {
            Ok(CommandKind::AcquireLease) => {
                ReplyV1::accept(cmd.request_seq, daemon_id, RobotStateCode::Idle)
                    .with_lease(42, 2000)
            }
            Ok(_) => ReplyV1::accept(cmd.request_seq, daemon_id, RobotStateCode::Running)
                .with_lease(cmd.lease_token, 1500),
            Err((reason, field)) => ReplyV1::refuse(
                cmd.request_seq,
                reason,
                field,
                daemon_id,
                RobotStateCode::Idle,
            ),
        }
    };

    let exchange = |cmd: CommandV2| -> Result<ReplyV1, Box<dyn core::error::Error>> {
        let request = client.loan_uninit()?;
        let request = request.write_payload(cmd);
        let pending = request.send()?;
        let active = poll("request", || Ok(server.receive()?))?;
        let received = *active.payload();
        assert_eq!(received, cmd);
        let response = active.loan_uninit()?;
        response.write_payload(answer(&received)).send()?;
        drop(active);
        let reply = poll("reply", || Ok(pending.receive()?.map(|r| *r.payload())))?;
        Ok(reply)
    };

    let reply = exchange(CommandV2::new(CommandKind::AcquireLease, 7, 0, 1))?;
    assert!(reply.accepted);
    assert_eq!(reply.request_seq, 1);
    assert_eq!(reply.lease_token, 42);
    assert_eq!(reply.lease_expires_in_ms, 2000);
    assert_eq!(reply.daemon_instance_id, daemon_id);
    assert_eq!(reply.reason(), Ok(RefusalReason::Accepted));

    let params = TaskParamsV2 {
        f_imp_max: 10.0,
        f_ref: 30.0,
        hold_s: 2.0,
        max_travel_m: 0.15,
        timeout_s: 60.0,
        depth_m: 0.0,
        ..TaskParamsV2::base_down()
    };
    let start = CommandV2::new(CommandKind::StartProbe, 7, 42, 2).with_params(params);
    let reply = exchange(start)?;
    assert!(reply.accepted);
    assert_eq!(reply.robot_state(), Ok(RobotStateCode::Running));

    let bad = CommandV2::new(CommandKind::StartProbe, 7, 42, 3).with_params(TaskParamsV2 {
        timeout_s: f64::INFINITY,
        ..params
    });
    let reply = exchange(bad)?;
    assert!(!reply.accepted);
    assert_eq!(reply.request_seq, 3);
    assert_eq!(reply.reason(), Ok(RefusalReason::NotFinite));
    assert_eq!(reply.field(), Ok(FieldId::TimeoutS));
    Ok(())
}

#[test]
fn a_state_event_wakes_a_listener() -> TestResult {
    quiet();
    let node = ipc::node("osif-msgs-test-event")?;
    let prefix = unique("event");
    let listener = ipc::state_listener(&node, &prefix)?;
    let notifier = ipc::state_notifier(&node, &prefix)?;

    let woken = notifier.notify()?;
    assert_eq!(woken, 1);
    notifier.notify_with_custom_event_id(EventId::new(STATE_EVENT_CHANGED))?;
    let mut ids = Vec::new();
    let start = Instant::now();
    while ids.len() < 2 && start.elapsed() < WATCHDOG {
        listener.timed_wait(|e| ids.push(e.id.as_value()), Duration::from_millis(100))?;
    }
    ids.sort_unstable();
    assert_eq!(ids, vec![STATE_EVENT_NEW_STATE, STATE_EVENT_CHANGED]);
    Ok(())
}

#[test]
fn dead_nodes_can_be_listed_and_cleaned_up() -> TestResult {
    quiet();
    let node = ipc::node("osif-msgs-test-nodes")?;
    let mut found_self = false;
    Node::<osif_msgs::ipc::Ipc>::list(node.config(), |state| {
        if state.node_id() == node.id() {
            found_self = matches!(state, NodeState::Alive(_));
        }
        CallbackProgression::Continue
    })?;
    assert!(found_self, "a node sees itself alive in Node::list");
    // the daemon's start-up cleanup; reports counts, never fails
    let _counts = ipc::cleanup_dead_nodes(&node);
    Ok(())
}
