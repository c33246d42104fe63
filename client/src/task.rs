//! Running one task (probe or assemble) to its outcome: lease, start, renew while following the
//! state stream, summary, release.

use std::time::{Duration, Instant};

use osif_msgs::{
    CommandKind, ModeCode, RobotStateCode, StateV3, TaskId, TaskOutcomeCode, TaskParamsV2,
    TaskPhaseCode,
};

use crate::client::{Client, LeaseKeeper, POLL_INTERVAL, STATE_SILENCE_LIMIT};
use crate::error::Error;

/// Margin on top of the task's `timeout_s` before the client gives up on its own (daemon
/// time), s.
pub const TIMEOUT_MARGIN_S: f64 = 5.0;

/// What to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskRequest {
    /// [`TaskId::Probe`] or [`TaskId::Assemble`].
    pub task: TaskId,
    /// The parameters sent with the start command (a move: only `timeout_s`, the client's own
    /// limit).
    pub params: TaskParamsV2,
    /// A move's target and options ([`TaskId::Move`]).
    pub motion: Option<osif_msgs::MoveParamsV1>,
}

impl TaskRequest {
    /// A probe with `params` (`depth_m` is sent as given; a probe needs 0).
    #[must_use]
    pub fn probe(params: TaskParamsV2) -> Self {
        Self {
            task: TaskId::Probe,
            params,
            motion: None,
        }
    }

    /// An assembly with `params`.
    #[must_use]
    pub fn assemble(params: TaskParamsV2) -> Self {
        Self {
            task: TaskId::Assemble,
            params,
            motion: None,
        }
    }

    /// A move (`osif move`), given up on by the client after `timeout_s` of daemon time.
    #[must_use]
    pub fn moving(motion: osif_msgs::MoveParamsV1, timeout_s: f64) -> Self {
        Self {
            task: TaskId::Move,
            params: TaskParamsV2 {
                timeout_s,
                ..TaskParamsV2::zeroed()
            },
            motion: Some(motion),
        }
    }

    fn command(&self) -> CommandKind {
        match self.task {
            TaskId::Assemble => CommandKind::StartAssemble,
            TaskId::Move => CommandKind::Move,
            _ => CommandKind::StartProbe,
        }
    }
}

/// The live view of a running task, one per state sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// The task has been seen running (samples before that belong to the previous state).
    pub started: bool,
    /// Decoded `task_phase` (`None` for an unknown code).
    pub phase: Option<TaskPhaseCode>,
    /// Raw `task_phase`.
    pub phase_code: u32,
    /// α.
    pub alpha: f64,
    /// f̂, N.
    pub f_hat: f64,
    /// Decoded `mode`.
    pub mode: Option<ModeCode>,
    /// Travel below the start height, mm (positive down).
    pub travel_mm: f64,
    /// Daemon time since the task started, s.
    pub elapsed_s: f64,
    /// Impact↔force switches so far.
    pub switches: u32,
}

/// How a task went (the success value, and carried by `Aborted` / `Fault`).
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSummary {
    /// Which task.
    pub task: TaskId,
    /// The raw outcome code (0 if the task did not end).
    pub outcome_code: u32,
    /// The decoded outcome.
    pub outcome: Option<TaskOutcomeCode>,
    /// The last `fault_code`.
    pub fault_code: u32,
    /// Largest f̂ while the task ran, N.
    pub peak_f_hat: f64,
    /// f̂ of the last sample, N.
    pub final_f_hat: f64,
    /// Impact↔force switches.
    pub switches: u32,
    /// Daemon time from the task start to its outcome, s.
    pub duration_s: f64,
    /// Largest travel below the start height, mm.
    pub max_travel_mm: f64,
    /// Samples seen while the task ran.
    pub samples: u64,
    /// Gaps in `seq` (samples this client missed).
    pub gaps: u64,
    /// Samples lost in those gaps.
    pub lost: u64,
    /// Lease renewals confirmed.
    pub renewals: u64,
    /// Whether the lease was released cleanly at the end.
    pub lease_released: bool,
}

impl TaskSummary {
    fn new(task: TaskId) -> Self {
        Self {
            task,
            outcome_code: 0,
            outcome: None,
            fault_code: 0,
            peak_f_hat: 0.0,
            final_f_hat: 0.0,
            switches: 0,
            duration_s: 0.0,
            max_travel_mm: 0.0,
            samples: 0,
            gaps: 0,
            lost: 0,
            renewals: 0,
            lease_released: false,
        }
    }
}

/// How the task ended, before the lease is released.
enum End {
    Outcome,
    Failed(Error),
}

/// Tracks one task through the state stream.
struct Tracker {
    task: TaskId,
    started: bool,
    t0: f64,
    z0: f64,
    summary: TaskSummary,
}

impl Tracker {
    fn progress(&self, s: &StateV3) -> Progress {
        let (t0, z0) = if self.started {
            (self.t0, self.z0)
        } else {
            (s.time_s, s.axis_position())
        };
        Progress {
            started: self.started,
            phase: TaskPhaseCode::from_u32(s.task_phase),
            phase_code: s.task_phase,
            alpha: s.alpha,
            f_hat: s.f_hat,
            mode: ModeCode::from_u32(s.mode),
            travel_mm: (z0 - s.axis_position()) * 1e3,
            elapsed_s: s.time_s - t0,
            switches: s.phase_switches,
        }
    }

    /// Feeds one sample; `true` once the task has ended.
    fn feed(&mut self, s: &StateV3, start_wall: Instant) -> bool {
        let ours = s.task_id == self.task.as_u32();
        if !self.started {
            let running = (s.robot_state == RobotStateCode::Running.as_u32()
                || s.robot_state == RobotStateCode::Moving.as_u32())
                && s.task_outcome == TaskOutcomeCode::Running.as_u32();
            // A task that ended before this client saw it running still reports its outcome,
            // but only after a grace period, so an old outcome is never taken for the new one.
            let late_end = s.task_outcome != 0 && start_wall.elapsed() > Duration::from_secs(2);
            if ours && (running || late_end) {
                self.started = true;
                self.t0 = s.time_s;
                self.z0 = s.axis_position();
            } else {
                return false;
            }
        }
        let sm = &mut self.summary;
        sm.samples += 1;
        sm.peak_f_hat = sm.peak_f_hat.max(s.f_hat);
        sm.final_f_hat = s.f_hat;
        sm.switches = s.phase_switches;
        sm.fault_code = s.fault_code;
        sm.duration_s = s.time_s - self.t0;
        sm.max_travel_mm = sm.max_travel_mm.max((self.z0 - s.axis_position()) * 1e3);
        let faulted = s.robot_state == RobotStateCode::Fault.as_u32();
        if s.task_outcome != 0 || faulted {
            sm.outcome_code = s.task_outcome;
            sm.outcome = TaskOutcomeCode::from_u32(s.task_outcome);
            if faulted && s.task_outcome == 0 {
                sm.outcome = Some(TaskOutcomeCode::Fault);
                sm.outcome_code = TaskOutcomeCode::Fault.as_u32();
            }
            return true;
        }
        false
    }
}

/// Runs `request` to its outcome: acquires the lease, starts the task, follows the state stream
/// (1 ms polls) renewing the lease at 20 Hz, calls `on_sample` for every state sample (with the
/// task's progress), then releases the lease.
///
/// Ok only for outcome `completed`. Errors: `Refused` (lease or start refused), `Aborted`
/// (any other outcome but `fault`), `Fault` (outcome `fault` or robot state `fault`),
/// `Timeout` (no outcome after `timeout_s` + [`TIMEOUT_MARGIN_S`] of daemon time, or 4× that
/// in wall time; the task is stopped), `DaemonRestarted`, `DaemonLost` (no state for 1 s),
/// `LeaseLost`, `Interrupted` (Ctrl-C: the task is stopped, the lease released), `NoDaemon`.
pub fn run_task(
    client: &mut Client,
    request: &TaskRequest,
    mut on_sample: impl FnMut(&StateV3, &Progress) -> Result<(), Error>,
) -> Result<TaskSummary, Error> {
    let mut stream = client.state_stream()?;
    let first = stream.wait_for_sample(client, STATE_SILENCE_LIMIT)?;
    let instance = first.daemon_instance_id;
    let lease_reply = client.command(CommandKind::AcquireLease, TaskParamsV2::zeroed())?;
    if lease_reply.daemon_instance_id != instance {
        return Err(Error::DaemonRestarted {
            old: instance,
            new: lease_reply.daemon_instance_id,
        });
    }
    client.acquire_from_reply(&lease_reply);
    let started = match request.motion {
        Some(m) => client.start_move(m).map(|_| ()),
        None => client
            .command(request.command(), request.params)
            .map(|_| ()),
    };
    if let Err(e) = started {
        let _ = client.release_lease();
        return Err(e);
    }
    let start_wall = Instant::now();
    let mut keeper = LeaseKeeper::new(LeaseKeeper::DEFAULT_PERIOD);
    let mut tracker = Tracker {
        task: request.task,
        started: false,
        t0: first.time_s,
        z0: first.axis_position(),
        summary: TaskSummary::new(request.task),
    };
    let limit_s = request.params.timeout_s + TIMEOUT_MARGIN_S;
    let wall_limit = Duration::from_secs_f64((4.0 * limit_s).clamp(1.0, 1e6));
    let mut last_time = first.time_s;
    let end = loop {
        let mut ended = false;
        let drained = stream.drain(|s| {
            if s.daemon_instance_id != instance {
                return Err(Error::DaemonRestarted {
                    old: instance,
                    new: s.daemon_instance_id,
                });
            }
            last_time = s.time_s;
            if !ended {
                ended = tracker.feed(s, start_wall);
            }
            on_sample(s, &tracker.progress(s))
        });
        if let Err(e) = drained {
            break End::Failed(e);
        }
        if ended {
            break End::Outcome;
        }
        if let Err(e) = stream.check_alive() {
            break End::Failed(e);
        }
        let waited_s = if tracker.started {
            last_time - tracker.t0
        } else {
            last_time - first.time_s
        };
        if waited_s > limit_s || start_wall.elapsed() > wall_limit {
            let _ = client.stop();
            break End::Failed(Error::Timeout {
                waited_s,
                timeout_s: request.params.timeout_s,
            });
        }
        if let Err(e) = keeper.tick(client) {
            break End::Failed(e);
        }
        client.sleep(POLL_INTERVAL);
        if client.interrupted() {
            let _ = client.stop();
            break End::Failed(Error::Interrupted);
        }
    };
    keeper.cancel();
    let mut summary = tracker.summary;
    summary.gaps = stream.gaps();
    summary.lost = stream.lost();
    summary.renewals = keeper.renewals();
    let restarted = matches!(end, End::Failed(Error::DaemonRestarted { .. }));
    summary.lease_released = if restarted {
        false
    } else {
        client.release_lease().is_ok()
    };
    match end {
        End::Failed(e) => Err(e),
        End::Outcome => match summary.outcome {
            Some(TaskOutcomeCode::Completed) => Ok(summary),
            Some(TaskOutcomeCode::Fault) => Err(Error::Fault {
                fault_code: summary.fault_code,
                summary: Box::new(summary),
            }),
            Some(outcome) => Err(Error::Aborted {
                outcome,
                summary: Box::new(summary),
            }),
            None => Err(Error::UnknownOutcome {
                code: summary.outcome_code,
                summary: Box::new(summary),
            }),
        },
    }
}
