//! The service thread (non-RT): answers commands, keeps the lease, forwards setpoints, wakes
//! state listeners, logs the RT thread's events and feeds the systemd watchdog.
//!
//! Every command is checked here first (wire version, kind, lease, every parameter finite and
//! in range) and then handed to the RT thread, whose verdict (it alone knows the robot state at
//! that cycle) is the reply: either the whole command takes effect or nothing changes. The
//! parameters are checked by osif-msgs' validators ([`CommandV2::validate`],
//! [`SetpointV1::validate`]) with the config's ranges, so a client that validates with the same
//! limits gets the daemon's verdict.
//!
//! Setpoint samples (the setpoint service, last value wins) have no reply: each one is counted
//! as received, and as refused (with reason, field and seq) or applied in the state stream
//! (`StateV3::setpoints_*`). They are a mailbox: the newest valid one is forwarded, at most one
//! is in the RT queue at a time, so a flood costs the RT thread at most one setpoint per cycle
//! and never fills the queue a `Stop` must get through.
//!
//! Who may command (iceoryx2 has no access control: only the daemon's Unix user can open its
//! shared memory at all): one lease holder at a time for everything that moves the robot;
//! `Stop` and `Hold` from any client (anyone may stop the arm); `Status` from anyone. A lease
//! not renewed within `lease_timeout` expires; if a task was running the arm holds its pose.

use osif_control::task::{DirectionFrame, TaskKind, TaskLimits, TaskParams};
use osif_msgs::ipc;
use osif_msgs::{
    CommandKind, CommandV2, FieldId, RefusalReason, ReplyV1, SetpointV1, StateV3, TaskParamsV2,
    WIRE_VERSION,
};
use osif_rt::channels::{NonRtEnd, RtCommand, RtCommandKind, RtEvent};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Service-thread settings.
#[derive(Debug, Clone)]
pub struct SvcSettings {
    /// Service name prefix ("" in production).
    pub prefix: String,
    pub node_name: String,
    pub lease_timeout: Duration,
    pub state_event_hz: f64,
    pub task_limits: TaskLimits,
    /// How long to wait for the RT thread's verdict.
    pub ack_timeout: Duration,
    /// What a move is planned with (`None`: moves are refused as unknown).
    pub moves: Option<MoveSettings>,
}

/// The robot model and the `[motion]` table: the service thread checks every move's
/// reachability with them before it reaches the RT thread (`osif_control::reach`).
#[derive(Debug, Clone)]
pub struct MoveSettings {
    pub model: osif_hal::model::PandaModel,
    pub config: osif_control::motion::MotionConfig,
}

/// A move command's content as the controller's request, planned from the measured joint
/// positions `q0` (the joint limits, IK, the straight line; `Err`: the refusal, its field and
/// the reason in words, for the log).
pub fn plan_wire_move(
    moves: &MoveSettings,
    q0: &[f64; 7],
    m: &osif_msgs::MoveParamsV1,
) -> Result<osif_control::moving::MoveRequest, (RefusalReason, FieldId, String)> {
    use osif_control::reach::{Interpolation, MoveGoal, plan_guarded_move};
    use osif_msgs::{MoveInterpolation, MoveTarget};
    let cfg = &moves.config;
    let (goal, field) = match m.target() {
        Some(MoveTarget::Joints) => (
            MoveGoal::Joints(osif_hal::JointVector::from(m.q)),
            FieldId::MoveJoints,
        ),
        Some(MoveTarget::Pose) => {
            let [x, y, z, w] = m.o_q;
            let q =
                nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
            (
                MoveGoal::Pose {
                    position: nalgebra::Vector3::from(m.o_p),
                    orientation: Some(q.to_rotation_matrix()),
                },
                FieldId::MovePosition,
            )
        }
        Some(MoveTarget::Position) => (
            MoveGoal::Pose {
                position: nalgebra::Vector3::from(m.o_p),
                orientation: None,
            },
            FieldId::MovePosition,
        ),
        None => {
            return Err((
                RefusalReason::OutOfRange,
                FieldId::MoveTarget,
                "unknown target kind".into(),
            ));
        }
    };
    let interpolation = match m.interpolation() {
        Some(MoveInterpolation::Joint) => Interpolation::Joint,
        Some(MoveInterpolation::Cartesian) => Interpolation::Cartesian,
        _ => Interpolation::Auto,
    };
    let q0 = osif_hal::JointVector::from(*q0);
    let contact_force_n = if m.contact_force_n > 0.0 {
        m.contact_force_n
    } else {
        cfg.contact_force_n
    };
    // `[motion] guard-speed`: the speed capped for the move's own threshold.
    let guarded = plan_guarded_move(
        &moves.model,
        cfg,
        &q0,
        &goal,
        interpolation,
        m.velocity_scale,
        contact_force_n,
    )
    .map_err(|e| (RefusalReason::Unreachable, field, e.to_string()))?;
    Ok(osif_control::moving::MoveRequest {
        plan: guarded.plan,
        joint_limits: cfg.joint_limits().scaled(m.velocity_scale),
        cartesian_limits: guarded
            .cartesian_limits(&cfg.cartesian_limits().scaled(m.velocity_scale)),
        contact_force_n,
        tracking: osif_control::moving::MoveTracking::Direct,
    })
}

/// The lease.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Lease {
    client: u64,
    token: u64,
    expires: Instant,
}

/// Why the service thread stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum SvcError {
    #[error(transparent)]
    Ipc(#[from] ipc::IpcError),
}

/// The service thread's state.
pub struct Service {
    settings: SvcSettings,
    rt: NonRtEnd,
    instance_id: u64,
    lease: Option<Lease>,
    next_token: u64,
    next_cmd: u64,
    /// `seq` of the last setpoint accepted under the current lease (reset with a new lease).
    last_setpoint_seq: u64,
    /// The newest valid setpoint not yet handed to the RT thread: (seq, f_ref_imp, f_ref).
    pending_setpoint: Option<(u64, Option<f64>, Option<f64>)>,
    /// Id of the `Setpoint` command in the RT queue, until the RT thread takes it.
    setpoint_in_flight: Option<u64>,
}

/// The wire's task parameters from the controller's (field by field; the kind is the command's).
pub fn wire_params(p: &TaskParams) -> TaskParamsV2 {
    TaskParamsV2 {
        f_imp_max: p.f_imp_max,
        f_ref: p.f_ref,
        hold_s: p.hold_s,
        max_travel_m: p.max_travel_m,
        timeout_s: p.timeout_s,
        depth_m: p.depth_m,
        direction: p.direction,
        clear_m: p.clear_m,
        direction_frame: match p.direction_frame {
            DirectionFrame::Base => osif_msgs::DirectionFrame::Base,
            DirectionFrame::Tool => osif_msgs::DirectionFrame::Tool,
        }
        .as_u32(),
        // N/m as an integer on the wire (0: the daemon's); a value the controller accepted is
        // within 100..1e7, which u32 holds exactly when rounded.
        k_e_max_n_per_m: if p.k_e_max.is_finite() && p.k_e_max > 0.0 {
            p.k_e_max.round().min(f64::from(u32::MAX)) as u32
        } else {
            0
        },
    }
}

/// The controller's task parameters from the wire's (field by field, no checks; an unknown
/// frame code, refused by the validation, reads as the base frame).
pub fn task_params(kind: TaskKind, p: &TaskParamsV2) -> TaskParams {
    TaskParams {
        kind,
        f_imp_max: p.f_imp_max,
        f_ref: p.f_ref,
        hold_s: p.hold_s,
        max_travel_m: p.max_travel_m,
        timeout_s: p.timeout_s,
        depth_m: p.depth_m,
        direction: p.direction,
        direction_frame: match p.frame() {
            Some(osif_msgs::DirectionFrame::Tool) => DirectionFrame::Tool,
            _ => DirectionFrame::Base,
        },
        clear_m: p.clear_m,
        k_e_max: f64::from(p.k_e_max_n_per_m),
    }
}

impl std::fmt::Debug for Service {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Service")
            .field("instance_id", &self.instance_id)
            .field("lease", &self.lease)
            .finish()
    }
}

impl Service {
    pub fn new(settings: SvcSettings, rt: NonRtEnd, instance_id: u64) -> Self {
        Self {
            rt,
            instance_id,
            lease: None,
            next_token: instance_id.rotate_left(17) | 1,
            next_cmd: 1,
            last_setpoint_seq: 0,
            pending_setpoint: None,
            setpoint_in_flight: None,
            settings,
        }
    }

    fn reply(&self, cmd: &CommandV2, reason: RefusalReason, field: FieldId) -> ReplyV1 {
        let mut r = ReplyV1::zeroed();
        r.request_seq = cmd.request_seq;
        r.accepted = reason == RefusalReason::Accepted;
        r.reason = reason as u32;
        r.field = field as u32;
        r.daemon_instance_id = self.instance_id;
        r.robot_state = self.rt.shared.robot_state_from_non_rt();
        r.wire_version = WIRE_VERSION;
        if let Some(l) = self.lease.filter(|l| l.client == cmd.client_id) {
            r.lease_token = l.token;
            r.lease_expires_in_ms = l
                .expires
                .saturating_duration_since(Instant::now())
                .as_millis() as u64;
        }
        r
    }

    fn lease_ok(&self, cmd: &CommandV2, now: Instant) -> Result<(), RefusalReason> {
        match self.lease {
            None => Err(RefusalReason::NoLease),
            Some(l) if l.expires <= now => Err(RefusalReason::NoLease),
            Some(l) if l.client != cmd.client_id => Err(RefusalReason::LeaseHeldByOther),
            Some(l) if l.token != cmd.lease_token => Err(RefusalReason::BadLeaseToken),
            Some(_) => Ok(()),
        }
    }

    /// Hands a command to the RT thread and waits (bounded) for its verdict.
    fn send_to_rt(&mut self, kind: RtCommandKind) -> RefusalReason {
        let id = self.next_cmd;
        self.next_cmd += 1;
        if !self.rt.write_from_non_rt(RtCommand { id, kind }) {
            tracing::error!("the RT command queue is full: the RT thread is not running");
            return RefusalReason::WrongState;
        }
        let start = Instant::now();
        while start.elapsed() < self.settings.ack_timeout {
            while let Some(ack) = self.rt.ack_from_rt() {
                if ack.id == id {
                    return ack.reason;
                }
            }
            if self.rt.shared.stopped.load(Ordering::Acquire) {
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        tracing::error!(
            "no verdict from the RT thread within {:?}",
            self.settings.ack_timeout
        );
        RefusalReason::WrongState
    }

    /// A validated move: planned here (the reachability check: refused with `Unreachable` and
    /// the target's field, the reason logged), then handed to the RT thread.
    fn start_move(&mut self, m: &osif_msgs::MoveParamsV1) -> (RefusalReason, FieldId) {
        let Some(moves) = self.settings.moves.as_ref() else {
            return (RefusalReason::UnknownCommand, FieldId::None);
        };
        let state = self.rt.shared.robot_state_from_non_rt();
        if state == osif_msgs::RobotStateCode::Fault as u32 {
            return (RefusalReason::Faulted, FieldId::None);
        }
        if state == osif_msgs::RobotStateCode::Running as u32
            || state == osif_msgs::RobotStateCode::Moving as u32
        {
            return (RefusalReason::WrongState, FieldId::None);
        }
        // The RT thread rewrites the joints every cycle; a lockstep daemon running flat out
        // keeps the seqlock busy for most of each cycle, so one burst of retries can miss.
        // This thread may wait: up to ~20 ms of further bursts.
        let mut q0 = self.rt.shared.joints.read();
        for _ in 0..200 {
            if q0.is_some() {
                break;
            }
            std::thread::sleep(Duration::from_micros(100));
            q0 = self.rt.shared.joints.read();
        }
        let Some(q0) = q0 else {
            tracing::error!("the RT thread's joint positions could not be read: move refused");
            return (RefusalReason::WrongState, FieldId::None);
        };
        match plan_wire_move(moves, &q0, m) {
            Ok(req) => (self.send_to_rt(RtCommandKind::Move(req)), FieldId::None),
            Err((reason, field, why)) => {
                tracing::info!(
                    reason = reason.as_str(),
                    field = field.as_str(),
                    "move refused: {why}"
                );
                (reason, field)
            }
        }
    }

    /// Answers one command. Public for tests.
    pub fn handle(&mut self, cmd: &CommandV2) -> ReplyV1 {
        let now = Instant::now();
        if cmd.check_version().is_err() {
            return self.reply(cmd, RefusalReason::VersionMismatch, FieldId::None);
        }
        let Ok(kind) = cmd.kind() else {
            return self.reply(cmd, RefusalReason::UnknownCommand, FieldId::None);
        };
        let needs_lease = !matches!(
            kind,
            CommandKind::AcquireLease | CommandKind::Stop | CommandKind::Hold | CommandKind::Status
        );
        if needs_lease && let Err(r) = self.lease_ok(cmd, now) {
            return self.reply(cmd, r, FieldId::None);
        }
        let (reason, field) = match kind {
            CommandKind::AcquireLease => match self.lease {
                Some(l) if l.expires > now && l.client != cmd.client_id => {
                    (RefusalReason::LeaseHeldByOther, FieldId::None)
                }
                _ => {
                    self.next_token = self
                        .next_token
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407)
                        | 1;
                    self.lease = Some(Lease {
                        client: cmd.client_id,
                        token: self.next_token,
                        expires: now + self.settings.lease_timeout,
                    });
                    // A new lease starts a new setpoint sequence (and drops the old holder's
                    // pending setpoint).
                    self.last_setpoint_seq = 0;
                    self.pending_setpoint = None;
                    self.rt
                        .shared
                        .lease_holder
                        .store(cmd.client_id, Ordering::Relaxed);
                    tracing::info!(client = cmd.client_id, "lease granted");
                    (RefusalReason::Accepted, FieldId::None)
                }
            },
            CommandKind::RenewLease => {
                if let Some(l) = self.lease.as_mut() {
                    l.expires = now + self.settings.lease_timeout;
                }
                (RefusalReason::Accepted, FieldId::None)
            }
            CommandKind::ReleaseLease => {
                self.clear_lease();
                tracing::info!(client = cmd.client_id, "lease released");
                // No task runs without a lease holder: releasing it mid-task holds the arm.
                if self.rt.shared.task_running.load(Ordering::Relaxed) {
                    let r = self.send_to_rt(RtCommandKind::LeaseLost);
                    tracing::warn!("lease released during a task: safe hold ({})", r.as_str());
                }
                (RefusalReason::Accepted, FieldId::None)
            }
            CommandKind::StartProbe | CommandKind::StartAssemble => {
                match cmd.validate(&self.settings.task_limits) {
                    Err((r, f)) => (r, f),
                    Ok(_) => {
                        let task = if kind == CommandKind::StartProbe {
                            TaskKind::Probe
                        } else {
                            TaskKind::Assemble
                        };
                        let params = task_params(task, &cmd.params);
                        (
                            self.send_to_rt(RtCommandKind::StartTask(params)),
                            FieldId::None,
                        )
                    }
                }
            }
            CommandKind::SetSetpoint => match cmd.validate(&self.settings.task_limits) {
                Err((r, f)) => (r, f),
                Ok(_) => (
                    self.send_to_rt(RtCommandKind::SetReferences {
                        f_imp_max: cmd.params.f_imp_max,
                        f_ref: cmd.params.f_ref,
                    }),
                    FieldId::None,
                ),
            },
            CommandKind::Stop => (self.send_to_rt(RtCommandKind::Stop), FieldId::None),
            CommandKind::Hold => (self.send_to_rt(RtCommandKind::Hold), FieldId::None),
            CommandKind::Recover => (self.send_to_rt(RtCommandKind::Recover), FieldId::None),
            CommandKind::Status => (RefusalReason::Accepted, FieldId::None),
            CommandKind::Move => match cmd.validate(&self.settings.task_limits) {
                Err((r, f)) => (r, f),
                Ok(_) => self.start_move(&cmd.motion),
            },
            CommandKind::SetPayload => match cmd.validate(&self.settings.task_limits) {
                Err((r, f)) => (r, f),
                Ok(_) => (
                    self.send_to_rt(RtCommandKind::SetPayload {
                        mass_kg: cmd.payload.mass_kg,
                        com_m: cmd.payload.com_m,
                    }),
                    FieldId::None,
                ),
            },
        };
        if reason != RefusalReason::Accepted {
            tracing::info!(
                client = cmd.client_id,
                command = kind.as_str(),
                reason = reason.as_str(),
                field = field.as_str(),
                "command refused"
            );
        } else if !matches!(kind, CommandKind::RenewLease | CommandKind::Status) {
            tracing::info!(
                client = cmd.client_id,
                command = kind.as_str(),
                "command accepted"
            );
        }
        self.reply(cmd, reason, field)
    }

    /// One setpoint sample from the setpoint service: counted, checked (lease token, newer
    /// `seq`, [`SetpointV1::validate`] with the config's ranges) and either refused (reason,
    /// field and seq into the state stream) or kept as the pending setpoint, merged field by
    /// field with an older pending one (the newest value of each field wins). Call
    /// [`Service::forward_setpoint`] after draining the samples.
    pub fn handle_setpoint(&mut self, s: &SetpointV1) {
        let stats = &self.rt.shared.setpoints;
        stats.received_from_non_rt();
        let now = Instant::now();
        let verdict = match self.lease.filter(|l| l.expires > now) {
            None => Err((RefusalReason::NoLease, FieldId::None)),
            Some(l) if s.lease_token != l.token => {
                Err((RefusalReason::BadLeaseToken, FieldId::None))
            }
            Some(_) if s.seq > self.last_setpoint_seq => s.validate(&self.settings.task_limits),
            // Content first, then the sequence (a malformed sample is reported as such).
            Some(_) => s
                .validate(&self.settings.task_limits)
                .and(Err((RefusalReason::StaleSequence, FieldId::None))),
        };
        if let Err((reason, field)) = verdict {
            stats.refused(s.seq, reason, field);
            return;
        }
        self.last_setpoint_seq = s.seq;
        let (old_imp, old_ref) = self.pending_setpoint.map_or((None, None), |p| (p.1, p.2));
        self.pending_setpoint = Some((s.seq, s.f_ref_imp().or(old_imp), s.f_ref().or(old_ref)));
    }

    /// Hands the pending setpoint to the RT thread unless the previous one is still in its
    /// queue (then it stays pending for the next call: last value wins). Never waits.
    pub fn forward_setpoint(&mut self) {
        if self
            .setpoint_in_flight
            .is_some_and(|id| !self.rt.shared.setpoints.rt_has_taken(id))
        {
            return;
        }
        self.setpoint_in_flight = None;
        let Some((seq, f_ref_imp, f_ref)) = self.pending_setpoint.take() else {
            return;
        };
        let id = self.next_cmd;
        let cmd = RtCommand {
            id,
            kind: RtCommandKind::Setpoint {
                seq,
                f_ref_imp,
                f_ref,
            },
        };
        if self.rt.write_from_non_rt(cmd) {
            self.next_cmd += 1;
            self.setpoint_in_flight = Some(id);
        } else {
            // The queue is full: the RT thread is not draining it (commands are refused the
            // same way); the setpoint is refused, not kept, so it cannot apply much later.
            self.rt
                .shared
                .setpoints
                .refused(seq, RefusalReason::WrongState, FieldId::None);
        }
    }

    /// No lease any more (released or expired): nobody holds it, and its pending setpoint is
    /// dropped.
    fn clear_lease(&mut self) {
        self.lease = None;
        self.pending_setpoint = None;
        self.rt.shared.lease_holder.store(0, Ordering::Relaxed);
    }

    /// Expires the lease; a task running under it is stopped into a safe hold.
    pub fn check_lease(&mut self) {
        if let Some(l) = self.lease.filter(|l| l.expires <= Instant::now()) {
            self.clear_lease();
            let running = self.rt.shared.task_running.load(Ordering::Relaxed);
            tracing::warn!(client = l.client, running, "lease expired");
            if running {
                let r = self.send_to_rt(RtCommandKind::LeaseLost);
                tracing::warn!("lease lost during a task: safe hold ({})", r.as_str());
            }
        }
    }

    /// Logs what the RT thread reported.
    pub fn drain_events(&mut self) -> bool {
        let mut changed = false;
        while let Some(e) = self.rt.event_from_rt() {
            changed = true;
            log_event(&e);
        }
        changed
    }

    /// Sends Shutdown and waits for the loop to end (bounded).
    pub fn shutdown(&mut self, wait: Duration) {
        let id = self.next_cmd;
        self.next_cmd += 1;
        let _ = self.rt.write_from_non_rt(RtCommand {
            id,
            kind: RtCommandKind::Shutdown,
        });
        let start = Instant::now();
        while !self.rt.shared.stopped.load(Ordering::Acquire) && start.elapsed() < wait {
            self.drain_events();
            std::thread::sleep(Duration::from_millis(1));
        }
        self.drain_events();
    }

    pub fn shared(&self) -> &osif_rt::channels::RtShared {
        &self.rt.shared
    }

    /// The lease as (client id, token), if one is held (expired or not). For tests.
    pub fn lease(&self) -> Option<(u64, u64)> {
        self.lease.map(|l| (l.client, l.token))
    }

    /// Commands handed to the RT thread so far (none for a refused command). For tests.
    pub fn commands_forwarded(&self) -> u64 {
        self.next_cmd - 1
    }

    /// The `seq` of the last setpoint accepted under the current lease. For tests.
    pub fn last_setpoint_seq(&self) -> u64 {
        self.last_setpoint_seq
    }

    /// The `seq` of the setpoint waiting to be forwarded, if any. For tests and benchmarks.
    pub fn pending_setpoint_seq(&self) -> Option<u64> {
        self.pending_setpoint.map(|p| p.0)
    }
}

fn log_event(e: &RtEvent) {
    match *e {
        RtEvent::Started { cycle_s } => tracing::info!(period_s = cycle_s, "RT loop started"),
        RtEvent::TaskStarted { cycle, task } => tracing::info!(cycle, task, "task started"),
        RtEvent::PhaseChanged { cycle, phase } => tracing::info!(cycle, phase, "task phase"),
        RtEvent::TaskFinished { cycle, outcome } => {
            tracing::info!(cycle, outcome, "task finished")
        }
        RtEvent::ModeSwitched {
            cycle,
            force_mode,
            f_hat,
        } => tracing::debug!(cycle, force_mode, f_hat, "mode switch"),
        RtEvent::PayloadDetected {
            cycle,
            mass_kg,
            com_offset_m,
            applied,
        } => {
            let [x, y, _] = com_offset_m;
            if applied {
                tracing::warn!(
                    cycle,
                    mass_kg,
                    com_offset_x_m = x,
                    com_offset_y_m = y,
                    "the tare measured an undeclared payload: applied to the model \
                     (tare-payload = \"apply\")"
                )
            } else {
                tracing::warn!(
                    cycle,
                    mass_kg,
                    com_offset_x_m = x,
                    com_offset_y_m = y,
                    "the tare measured an undeclared payload: task refused; declare it with \
                     [controller] payload-mass-kg (and payload-com-m, flange frame), or set \
                     tare-payload = \"apply\""
                )
            }
        }
        RtEvent::Fault { cycle, code } => tracing::error!(cycle, code, "fault latched"),
        RtEvent::Recovered { cycle } => tracing::info!(cycle, "recovered"),
        RtEvent::DeadlineMissed { cycle, run } => {
            tracing::warn!(cycle, run, "deadline missed")
        }
        RtEvent::ControllerFault { cycle, code } => {
            tracing::warn!(cycle, code, "controller fault (last good command held)")
        }
        RtEvent::HalError { cycle } => tracing::error!(cycle, "HAL error"),
        RtEvent::Stopped { cycle } => tracing::info!(cycle, "RT loop stopped"),
    }
}

/// The service thread's iceoryx2 ports. Opened before the RT thread starts publishing, so a
/// client that sees state can always command (a request sent before the server exists reaches
/// nobody).
pub struct Ports {
    _node: iceoryx2::prelude::Node<ipc::Ipc>,
    server: ipc::CommandServer,
    setpoints: ipc::SetpointSubscriber,
    notifier: ipc::StateNotifier,
    wake: ipc::WakeListener,
}

impl std::fmt::Debug for Ports {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Ports")
    }
}

impl Ports {
    /// Opens the command server, the setpoint subscriber, the state notifier and the wake
    /// listener.
    pub fn open(node_name: &str, prefix: &str) -> Result<Self, SvcError> {
        let node = ipc::node(&format!("{node_name}-svc"))?;
        Ok(Self {
            server: ipc::command_server(&node, prefix)?,
            setpoints: ipc::setpoint_subscriber(&node, prefix)?,
            notifier: ipc::state_notifier(&node, prefix)?,
            wake: ipc::wake_listener(&node, prefix)?,
            _node: node,
        })
    }
}

/// Runs the service thread until `stop` is set, then shuts the RT loop down.
pub fn run(mut svc: Service, ports: Ports, stop: Arc<AtomicBool>) -> Result<(), SvcError> {
    let Ports {
        server,
        setpoints,
        notifier,
        wake,
        ..
    } = &ports;
    let poll = poll_interval();
    let notify_every = if svc.settings.state_event_hz > 0.0 {
        Duration::from_secs_f64(1.0 / svc.settings.state_event_hz)
    } else {
        Duration::MAX
    };
    let mut last_notify = Instant::now();
    let mut last_cycles = 0;
    let mut last_watchdog = Instant::now();
    let watchdog = watchdog_interval();
    let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Ready]);
    while !stop.load(Ordering::Relaxed) && !svc.shared().stopped.load(Ordering::Acquire) {
        while let Ok(Some(active)) = server.receive() {
            let cmd = *active.payload();
            let reply = svc.handle(&cmd);
            if active.send_copy(reply).is_err() {
                tracing::warn!(client = cmd.client_id, "reply could not be sent");
            }
        }
        while let Ok(Some(sample)) = setpoints.receive() {
            let s = *sample.payload();
            svc.handle_setpoint(&s);
        }
        svc.forward_setpoint();
        svc.check_lease();
        if svc.drain_events() {
            let _ = notifier.notify_with_custom_event_id(iceoryx2::prelude::EventId::new(
                osif_msgs::STATE_EVENT_CHANGED,
            ));
        }
        if last_notify.elapsed() >= notify_every {
            last_notify = Instant::now();
            let _ = notifier.notify();
        }
        if watchdog.is_some_and(|w| last_watchdog.elapsed() >= w) {
            // Only while the RT loop is alive: its cycle counter moves.
            let c = svc.shared().cycles_from_non_rt();
            if c != last_cycles {
                let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Watchdog]);
            }
            last_cycles = c;
            last_watchdog = Instant::now();
        }
        wait_for_input(wake, poll);
    }
    let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Stopping]);
    svc.shutdown(Duration::from_secs(2));
    Ok(())
}

/// The service thread's longest wait between polls ([`osif_msgs::WAKE_POLL_INTERVAL_US`]).
pub fn poll_interval() -> Duration {
    Duration::from_micros(osif_msgs::WAKE_POLL_INTERVAL_US)
}

/// The service thread's pacing: waits for a client's wake event (a setpoint or a command just
/// arrived: it reaches the RT queue one event wake-up after it was published, measured by
/// `ipc-latency`) or `poll`, whichever is first, so the housekeeping (lease, RT events, state
/// notifications, watchdog) runs at least every `poll` without spinning a core.
///
/// Written with `poll(2)` on the listener's socket, not `Listener::timed_wait`: iceoryx2's
/// datagram-socket listener waits with `SO_RCVTIMEO`, which the kernel rounds up to whole
/// scheduler ticks (measured: a 1 ms timeout took 2.9 ms median, 8.5 ms p99 here), while
/// `poll`'s timeout is a high-resolution timer.
pub fn wait_for_input(wake: &ipc::WakeListener, poll: Duration) {
    use iceoryx2::prelude::FileDescriptorBased;
    // SAFETY: the descriptor belongs to `wake`, which outlives this call; it is only polled.
    let fd = unsafe { wake.file_descriptor().native_handle() };
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ms = i32::try_from(poll.as_millis().max(1)).unwrap_or(i32::MAX);
    // SAFETY: one valid, initialised pollfd for the duration of the call.
    let n = unsafe { libc::poll(&mut pfd, 1, ms) };
    if n > 0 {
        // Consume the notifications (the samples and requests themselves are drained by the
        // loop), so the next poll blocks again.
        let _ = wake.try_wait(|_| {});
    } else if n < 0 {
        // EINTR (a signal: the loop checks its stop flag) or a broken descriptor: never spin.
        std::thread::sleep(poll);
    }
}

/// Half the systemd watchdog period, when systemd asked for one.
fn watchdog_interval() -> Option<Duration> {
    let mut usec = 0;
    if sd_notify::watchdog_enabled(false, &mut usec) && usec > 0 {
        Some(Duration::from_micros(usec / 2))
    } else {
        None
    }
}

/// The state a client would see (for tests of the service logic).
pub fn empty_state() -> StateV3 {
    StateV3::zeroed()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_parameters_round_trip_through_the_wire() {
        for p in [TaskParams::probe(), TaskParams::assemble()] {
            assert_eq!(task_params(p.kind, &wire_params(&p)), p);
        }
    }
}
