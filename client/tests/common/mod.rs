//! A fake osifd for the client tests: its own iceoryx2 node, command server and state
//! publisher (services under a prefix unique to the test), answering commands with the
//! protocol's lease rules and publishing a scripted task at ~1 kHz. Every wait is bounded.
#![allow(dead_code)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use osif_client::ServiceNames;
use osif_msgs::*;
use osif_testkit::Watchdog;

/// The client tests' watchdog (60 s; every test here waits on IPC), with iceoryx2 quiet.
pub fn watchdog(test: &str) -> Watchdog {
    set_log_level(LogLevel::Error);
    Watchdog::arm(test, Duration::from_secs(60))
}

/// What the fake task does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Script {
    /// Tare, approach, contact, hold, retract, completed.
    Complete,
    /// Tare, approach for twice as long, aborted: no contact.
    NoContact,
    /// Halfway through the approach the daemon "restarts": new instance id, seq from 0.
    RestartMidTask,
}

/// How the fake publishes.
#[derive(Debug, Clone)]
pub enum Publishing {
    /// A state every ~1 ms, the task as scripted.
    Continuous(Script),
    /// Exactly `count` idle samples after `go` is set, each only once the reader has
    /// acknowledged (in `ack`, as seq + 1) the sample two before it: never more than two unread.
    FlowControlled {
        count: u64,
        go: Arc<AtomicBool>,
        ack: Arc<AtomicU64>,
    },
}

#[derive(Debug, Default)]
pub struct FakeReport {
    /// Every command, with the lease token it carried.
    pub commands: Vec<(Option<CommandKind>, u64)>,
    pub published: u64,
    /// The lease expired while a task ran (the client did not renew).
    pub lease_expired_in_task: bool,
}

impl FakeReport {
    pub fn count(&self, kind: CommandKind) -> usize {
        self.commands
            .iter()
            .filter(|(k, _)| *k == Some(kind))
            .count()
    }
}

pub struct FakeDaemon {
    pub prefix: String,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<FakeReport>>,
}

/// Samples per scripted phase.
pub const PHASE_SAMPLES: u64 = 60;
/// The fake's lease lifetime, ms (the daemon's default).
pub const LEASE_MS: u64 = 250;

impl FakeDaemon {
    pub fn start(prefix: &str, publishing: Publishing) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let names = ServiceNames::with_prefix(prefix);
        let flag = Arc::clone(&stop);
        let handle = std::thread::spawn(move || run(names, publishing, flag, tx));
        rx.recv_timeout(Duration::from_secs(10))
            .expect("the fake daemon did not come up");
        Self {
            prefix: prefix.to_owned(),
            stop,
            handle: Some(handle),
        }
    }

    pub fn finish(mut self) -> FakeReport {
        self.stop.store(true, Ordering::Relaxed);
        self.handle
            .take()
            .unwrap()
            .join()
            .expect("the fake daemon panicked")
    }
}

impl Drop for FakeDaemon {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

struct Lease {
    token: u64,
    holder: u64,
    expires: Instant,
}

struct Fake {
    instance: u64,
    seq: u64,
    cycles: u64,
    lease: Option<Lease>,
    next_token: u64,
    robot: RobotStateCode,
    task: TaskId,
    script: Script,
    /// Samples since the task started; None when no task runs.
    step: Option<u64>,
    outcome: TaskOutcomeCode,
    restarted: bool,
}

const Z0: f64 = 0.4869;

impl Fake {
    fn reply(&self, cmd: &CommandV2) -> ReplyV1 {
        ReplyV1::accept(cmd.request_seq, self.instance, self.robot)
    }

    fn refuse(&self, cmd: &CommandV2, reason: RefusalReason, field: FieldId) -> ReplyV1 {
        ReplyV1::refuse(cmd.request_seq, reason, field, self.instance, self.robot)
    }

    fn lease_ok(&self, cmd: &CommandV2) -> Result<(), RefusalReason> {
        match &self.lease {
            None => Err(RefusalReason::NoLease),
            Some(l) if l.holder != cmd.client_id => Err(RefusalReason::LeaseHeldByOther),
            Some(l) if l.token != cmd.lease_token => Err(RefusalReason::BadLeaseToken),
            Some(_) => Ok(()),
        }
    }

    fn handle(&mut self, cmd: &CommandV2) -> ReplyV1 {
        let kind = match cmd.decode() {
            Ok(k) => k,
            Err(e) => return self.refuse(cmd, e.refusal(), FieldId::None),
        };
        let needs_lease = !matches!(
            kind,
            CommandKind::AcquireLease | CommandKind::Status | CommandKind::Stop | CommandKind::Hold
        );
        if needs_lease && let Err(r) = self.lease_ok(cmd) {
            return self.refuse(cmd, r, FieldId::None);
        }
        let lease_ms = Duration::from_millis(LEASE_MS);
        match kind {
            CommandKind::AcquireLease => {
                if let Some(l) = &self.lease
                    && l.holder != cmd.client_id
                {
                    return self.refuse(cmd, RefusalReason::LeaseHeldByOther, FieldId::None);
                }
                self.next_token += 1;
                let token = 0x1000 + self.next_token;
                self.lease = Some(Lease {
                    token,
                    holder: cmd.client_id,
                    expires: Instant::now() + lease_ms,
                });
                self.reply(cmd).with_lease(token, LEASE_MS)
            }
            CommandKind::RenewLease => {
                let l = self.lease.as_mut().unwrap();
                l.expires = Instant::now() + lease_ms;
                let token = l.token;
                self.reply(cmd).with_lease(token, LEASE_MS)
            }
            CommandKind::ReleaseLease => {
                self.lease = None;
                if self.step.is_some() {
                    self.end(TaskOutcomeCode::Stopped);
                }
                self.reply(cmd)
            }
            CommandKind::StartProbe | CommandKind::StartAssemble => {
                let limits = TaskLimits::DEFAULT;
                let checked = if kind == CommandKind::StartProbe {
                    cmd.params.validate_probe(&limits)
                } else {
                    cmd.params.validate_assemble(&limits)
                };
                if let Err((reason, field)) = checked {
                    return self.refuse(cmd, reason, field);
                }
                if self.robot == RobotStateCode::Running {
                    return self.refuse(cmd, RefusalReason::WrongState, FieldId::None);
                }
                self.task = if kind == CommandKind::StartProbe {
                    TaskId::Probe
                } else {
                    TaskId::Assemble
                };
                self.robot = RobotStateCode::Running;
                self.step = Some(0);
                self.outcome = TaskOutcomeCode::Running;
                self.token_of(cmd)
            }
            CommandKind::Stop | CommandKind::Hold => {
                if self.step.is_some() {
                    self.end(TaskOutcomeCode::Stopped);
                }
                self.robot = RobotStateCode::Holding;
                self.reply(cmd)
            }
            _ => self.reply(cmd),
        }
    }

    fn token_of(&self, cmd: &CommandV2) -> ReplyV1 {
        let r = self.reply(cmd);
        match &self.lease {
            Some(l) => r.with_lease(l.token, LEASE_MS),
            None => r,
        }
    }

    fn end(&mut self, outcome: TaskOutcomeCode) {
        self.outcome = outcome;
        self.step = None;
        self.robot = RobotStateCode::Holding;
    }

    /// Advances the task one sample and returns the state to publish.
    fn state(&mut self) -> StateV3 {
        let mut s = StateV3::new();
        s.daemon_instance_id = self.instance;
        s.seq = self.seq;
        s.time_s = self.cycles as f64 * 1e-3;
        s.cycles = self.cycles;
        s.o_p_tcp = [0.3069, 0.0, Z0];
        s.has_ground_truth = true;
        s.robot_state = self.robot.as_u32();
        s.task_id = self.task.as_u32();
        s.task_outcome = self.outcome.as_u32();
        s.lease_holder_id = self.lease.as_ref().map_or(0, |l| l.holder);
        s.last_compute_ns = 15_000;
        s.last_wake_latency_ns = 8_000;
        if let Some(step) = self.step {
            let n = PHASE_SAMPLES;
            let (phase, f, z, force) = match (self.script, step / n) {
                (_, 0) => (TaskPhaseCode::Tare, 0.0, Z0, false),
                (Script::NoContact, 1 | 2) | (_, 1) => (
                    TaskPhaseCode::Approach,
                    0.0,
                    Z0 - 1e-4 * (step - n) as f64,
                    false,
                ),
                (Script::NoContact, _) => {
                    self.end(TaskOutcomeCode::NoContact);
                    (
                        TaskPhaseCode::Finished,
                        0.0,
                        Z0 - 1e-4 * n as f64 * 2.0,
                        false,
                    )
                }
                (_, 2) => {
                    let r = (step - 2 * n) as f64 / n as f64;
                    (TaskPhaseCode::Contact, 30.0 * r, Z0 - 0.006, r > 0.2)
                }
                (_, 3) => (TaskPhaseCode::Hold, 30.0, Z0 - 0.006, true),
                (_, 4) => (TaskPhaseCode::Retract, 0.0, Z0 - 0.003, false),
                _ => {
                    self.end(TaskOutcomeCode::Completed);
                    (TaskPhaseCode::Finished, 0.0, Z0, false)
                }
            };
            if self.script == Script::RestartMidTask && step == n + n / 2 && !self.restarted {
                self.restarted = true;
                self.instance = self.instance.wrapping_mul(31).wrapping_add(7);
                self.seq = 0;
                self.lease = None;
                self.step = None;
                self.robot = RobotStateCode::Idle;
                self.task = TaskId::None;
                s.daemon_instance_id = self.instance;
                s.seq = 0;
            }
            s.task_phase = phase.as_u32();
            s.f_hat = f;
            s.f_ext_hat_o[2] = f;
            s.f_ext_true_o[2] = (f - 0.2).max(0.0);
            s.o_p_tcp[2] = z;
            s.mode = if force {
                ModeCode::Force
            } else {
                ModeCode::Impact
            }
            .as_u32();
            s.alpha = if force { 0.9 } else { 0.0 };
            s.k_t = if force { 2000.0 } else { 0.0 };
            s.phase_switches = u32::from(step > 2 * n + n / 5);
            if let Some(st) = self.step.as_mut() {
                *st += 1;
            }
        } else {
            s.task_phase = if self.outcome.is_finished() {
                TaskPhaseCode::Finished.as_u32()
            } else {
                TaskPhaseCode::None.as_u32()
            };
        }
        s.robot_state = self.robot.as_u32();
        s.task_outcome = self.outcome.as_u32();
        self.seq += 1;
        self.cycles += 1;
        s
    }
}

fn run(
    names: ServiceNames,
    publishing: Publishing,
    stop: Arc<AtomicBool>,
    ready: mpsc::Sender<()>,
) -> FakeReport {
    let node = NodeBuilder::new().create::<osif_msgs::ipc::Ipc>().unwrap();
    // The daemon's own openers: the fake serves with exactly the daemon's QoS.
    let command = osif_msgs::ipc::command_service(&node, names.prefix()).unwrap();
    let server = command.server_builder().create().unwrap();
    let state = osif_msgs::ipc::state_service(&node, names.prefix()).unwrap();
    let publisher = state
        .publisher_builder()
        .max_loaned_samples(STATE_PUBLISHER_MAX_LOANED_SAMPLES)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .unwrap();
    let script = match &publishing {
        Publishing::Continuous(s) => *s,
        Publishing::FlowControlled { .. } => Script::Complete,
    };
    let mut fake = Fake {
        instance: 0x05F1_D000_0000_0001 ^ u64::from(std::process::id()),
        seq: 0,
        cycles: 0,
        lease: None,
        next_token: 0,
        robot: RobotStateCode::Idle,
        task: TaskId::None,
        script,
        step: None,
        outcome: TaskOutcomeCode::Running,
        restarted: false,
    };
    let mut report = FakeReport::default();
    ready.send(()).unwrap();
    let start = Instant::now();
    while !stop.load(Ordering::Relaxed) && start.elapsed() < Duration::from_secs(40) {
        while let Some(active) = server.receive().unwrap() {
            let cmd = *active.payload();
            report.commands.push((cmd.kind().ok(), cmd.lease_token));
            let reply = fake.handle(&cmd);
            active.send_copy(reply).unwrap();
        }
        if fake
            .lease
            .as_ref()
            .is_some_and(|l| Instant::now() > l.expires)
        {
            fake.lease = None;
            if fake.step.is_some() {
                report.lease_expired_in_task = true;
                fake.end(TaskOutcomeCode::Stopped);
            }
        }
        match &publishing {
            Publishing::Continuous(_) => {
                publisher.send_copy(fake.state()).unwrap();
                report.published += 1;
            }
            Publishing::FlowControlled { count, go, ack } => {
                if go.load(Ordering::Relaxed) && report.published < *count {
                    let seq = report.published;
                    // wait until the reader has sample seq - 2 (bounded)
                    let wait = Instant::now();
                    while seq >= 2
                        && ack.load(Ordering::Relaxed) < seq - 1
                        && wait.elapsed() < Duration::from_secs(10)
                    {
                        std::thread::sleep(Duration::from_micros(200));
                    }
                    publisher.send_copy(fake.state()).unwrap();
                    report.published += 1;
                    continue;
                }
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    report
}
