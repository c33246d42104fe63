//! Real iceoryx2 round trips in one process, with the QoS constants of the crate: state over
//! publish-subscribe, a command and its reply over request-response, and a state event. Every
//! wait is a bounded loop (watchdog), and every service name is unique to this process and test.

use core::time::Duration;
use std::time::Instant;

use iceoryx2::prelude::*;
use osif_msgs::*;

type TestResult = Result<(), Box<dyn core::error::Error>>;

const WATCHDOG: Duration = Duration::from_secs(5);

fn quiet() {
    set_log_level(LogLevel::Error);
}

fn unique(service: &str, test: &str) -> Result<ServiceName, Box<dyn core::error::Error>> {
    let name = format!("{service}-test/{}/{test}", std::process::id());
    Ok(name.as_str().try_into()?)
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

fn sample_state(seq: u64) -> StateV2 {
    let mut s = StateV2::new();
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
    s.z_c_latched = 0.4801; // finite, so the sample compares equal to itself
    s.has_ground_truth = true;
    s.f_ext_true_o = [0.0, 0.0, -12.4, 0.0, 0.0, 0.0];
    s.cycles = seq + 1;
    s
}

#[test]
fn state_round_trips_over_publish_subscribe() -> TestResult {
    quiet();
    let node = NodeBuilder::new().create::<osif_msgs::ipc::Ipc>()?;
    let service = node
        .service_builder(&unique(STATE_SERVICE, "state")?)
        .publish_subscribe::<StateV2>()
        .max_publishers(STATE_MAX_PUBLISHERS)
        .max_subscribers(STATE_MAX_SUBSCRIBERS)
        .history_size(STATE_HISTORY_SIZE)
        .subscriber_max_buffer_size(STATE_SUBSCRIBER_BUFFER_SIZE)
        .subscriber_max_borrowed_samples(STATE_SUBSCRIBER_MAX_BORROWED_SAMPLES)
        .enable_safe_overflow(STATE_SAFE_OVERFLOW)
        .max_nodes(MAX_NODES)
        .open_or_create()?;
    let publisher = service
        .publisher_builder()
        .max_loaned_samples(STATE_PUBLISHER_MAX_LOANED_SAMPLES)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()?;
    let subscriber = service.subscriber_builder().create()?;

    // one sample: loan_uninit + write_payload + send, then receive and compare
    let sent = sample_state(0);
    let sample = publisher.loan_uninit()?;
    let sample = sample.write_payload(sent);
    let receivers = sample.send()?;
    assert_eq!(receivers, 1);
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
    let late = service.subscriber_builder().create()?;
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
    let node = NodeBuilder::new().create::<osif_msgs::ipc::Ipc>()?;
    let service = node
        .service_builder(&unique(COMMAND_SERVICE, "command")?)
        .request_response::<CommandV1, ReplyV1>()
        .max_servers(COMMAND_MAX_SERVERS)
        .max_clients(COMMAND_MAX_CLIENTS)
        .max_active_requests_per_client(COMMAND_MAX_ACTIVE_REQUESTS_PER_CLIENT)
        .max_loaned_requests(COMMAND_MAX_LOANED_REQUESTS)
        .max_response_buffer_size(COMMAND_MAX_RESPONSE_BUFFER_SIZE)
        .max_borrowed_responses_per_pending_response(
            COMMAND_MAX_BORROWED_RESPONSES_PER_PENDING_RESPONSE,
        )
        .enable_safe_overflow_for_requests(COMMAND_SAFE_OVERFLOW_FOR_REQUESTS)
        .enable_safe_overflow_for_responses(COMMAND_SAFE_OVERFLOW_FOR_RESPONSES)
        .enable_fire_and_forget_requests(COMMAND_FIRE_AND_FORGET)
        .max_nodes(MAX_NODES)
        .open_or_create()?;
    // the server must exist before the client sends, or the request reaches nobody
    let server = service
        .server_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()?;
    let client = service.client_builder().create()?;

    let daemon_id = 0x0123_4567_89AB_CDEF;
    let limits = TaskLimits::DEFAULT;
    // a daemon stand-in: validate, then answer
    let answer = |cmd: &CommandV1| -> ReplyV1 {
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

    let exchange = |cmd: CommandV1| -> Result<ReplyV1, Box<dyn core::error::Error>> {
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

    let reply = exchange(CommandV1::new(CommandKind::AcquireLease, 7, 0, 1))?;
    assert!(reply.accepted);
    assert_eq!(reply.request_seq, 1);
    assert_eq!(reply.lease_token, 42);
    assert_eq!(reply.lease_expires_in_ms, 2000);
    assert_eq!(reply.daemon_instance_id, daemon_id);
    assert_eq!(reply.reason(), Ok(RefusalReason::Accepted));

    let params = TaskParamsV1 {
        f_imp_max: 10.0,
        f_ref: 30.0,
        hold_s: 2.0,
        max_travel_m: 0.15,
        timeout_s: 60.0,
        depth_m: 0.0,
    };
    let start = CommandV1::new(CommandKind::StartProbe, 7, 42, 2).with_params(params);
    let reply = exchange(start)?;
    assert!(reply.accepted);
    assert_eq!(reply.robot_state(), Ok(RobotStateCode::Running));

    let bad = CommandV1::new(CommandKind::StartProbe, 7, 42, 3).with_params(TaskParamsV1 {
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
    let node = NodeBuilder::new().create::<osif_msgs::ipc::Ipc>()?;
    let service = node
        .service_builder(&unique(STATE_EVENT_SERVICE, "event")?)
        .event()
        .max_notifiers(STATE_EVENT_MAX_NOTIFIERS)
        .max_listeners(STATE_EVENT_MAX_LISTENERS)
        .event_id_max_value(STATE_EVENT_ID_MAX_VALUE)
        .notifier_dead_event(EventId::new(STATE_EVENT_NOTIFIER_DEAD))
        .max_nodes(MAX_NODES)
        .open_or_create()?;
    let listener = service.listener_builder().create()?;
    let notifier = service
        .notifier_builder()
        .default_event_id(EventId::new(STATE_EVENT_NEW_STATE))
        .create()?;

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
    let node = NodeBuilder::new().create::<osif_msgs::ipc::Ipc>()?;
    let mut found_self = false;
    Node::<osif_msgs::ipc::Ipc>::list(node.config(), |state| {
        if state.node_id() == node.id() {
            found_self = matches!(state, NodeState::Alive(_));
        }
        CallbackProgression::Continue
    })?;
    assert!(found_self, "a node sees itself alive in Node::list");
    // the daemon's start-up cleanup; reports counts, never fails
    let _report = node.try_cleanup_dead_nodes();
    Ok(())
}
