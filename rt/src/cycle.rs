//! One control cycle of osifd, the same code in the daemon's RT thread and in in-process
//! experiments: read the HAL → apply the pending commands (the robot state machine) → the
//! controller (Figure 2) → the safety guard (the single choke point) → write the HAL → build
//! the state message. No IO besides the HAL, no allocation, no lock, no logging: events go to
//! the caller through a closure (a lock-free queue in the daemon).
//!
//! Robot state machine: Idle (no task since start; stiff hold) → Running (a task) → Holding
//! (the task ended, or hold/stop/lease loss) → Running …; any guard trip or robot fault →
//! Fault, latched until `Recover` (which re-initialises the controller at the measured state).

use crate::channels::{RtAck, RtCommand, RtCommandKind, RtEvent, SetpointCounts};
use crate::codes::ToWire;
use crate::timing::TimingStats;
use nalgebra::{UnitQuaternion, Vector3};
use osif_control::adapt::Mode;
use osif_control::controller::{Controller, ControllerInput, ControllerOutput};
use osif_control::safety::{Guard, GuardInput};
use osif_control::task::{AbortReason, TaskOutcome};
use osif_hal::model::RigidInertia;
use osif_hal::{Hal, JointState, JointVector, TorqueCommand};
use osif_msgs::{FaultKind, RefusalReason, RobotStateCode, StateV3};

/// The robot state (wire codes of [`RobotStateCode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotState {
    Idle,
    Holding,
    Running,
    Fault,
    /// A move runs (`osif move`); it ends holding.
    Moving,
}

impl RobotState {
    /// The wire code (the conversion in [`crate::codes`]).
    pub fn code(self) -> RobotStateCode {
        self.into()
    }
}

/// Why a cycle could not run.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CycleError {
    #[error("the HAL read failed: {0}")]
    Read(osif_hal::HalError),
}

/// Everything one cycle needs, built before the loop (rule 2: the loop only borrows).
#[derive(Debug)]
pub struct Cycle<H: Hal> {
    pub hal: H,
    controller: Controller,
    guard: Guard,
    robot_state: RobotState,
    state: JointState,
    out: ControllerOutput,
    written: JointVector,
    msg: StateV3,
    cycles: u64,
    instance_id: u64,
    lease_holder: u64,
    setpoints: SetpointCounts,
    last_phase: u32,
    last_mode: Mode,
    /// Payload diagnoses reported so far (`Controller::tare_payload`).
    payloads_seen: u64,
    fault: u32,
    hal_errors: u64,
    /// Consecutive reads that repeated the previous sample's `seq` (a frozen state packet).
    stale_run: u32,
    pub timing: TimingStats,
}

impl<H: Hal> Cycle<H> {
    /// Setup, from the state the controller was built at (allocates nothing after this).
    /// The cycle with the default controller (`ControllerConfig::default()`) on `model` and
    /// the default safety limits, `initial` being the first state `hal` read: what the tests
    /// and benches run (osifd builds its own from the configuration).
    pub fn with_defaults(
        hal: H,
        model: osif_hal::model::PandaModel,
        initial: JointState,
        instance_id: u64,
    ) -> Result<Self, String> {
        let controller = Controller::new(
            osif_control::controller::ControllerConfig::default(),
            model,
            &hal.capabilities(),
            &initial,
        )
        .map_err(|e| e.to_string())?;
        let guard =
            Guard::new(osif_control::safety::SafetyLimits::default()).map_err(|e| e.to_string())?;
        Self::new(hal, controller, guard, instance_id, initial).map_err(|e| e.to_string())
    }

    pub fn new(
        hal: H,
        controller: Controller,
        guard: Guard,
        instance_id: u64,
        state: JointState,
    ) -> Result<Self, CycleError> {
        let out = *controller.last_output();
        let mut msg = StateV3::zeroed();
        msg.daemon_instance_id = instance_id;
        Ok(Self {
            hal,
            controller,
            guard,
            robot_state: RobotState::Idle,
            state,
            out,
            written: JointVector::zeros(),
            msg,
            cycles: 0,
            instance_id,
            lease_holder: 0,
            setpoints: SetpointCounts::default(),
            last_phase: 0,
            last_mode: Mode::Impact,
            payloads_seen: 0,
            fault: 0,
            hal_errors: 0,
            stale_run: 0,
            timing: TimingStats::new(),
        })
    }

    pub fn robot_state(&self) -> RobotState {
        self.robot_state
    }

    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The controller, to drive it directly in-process (tests and experiments: commands that
    /// have no wire form yet, such as a move).
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    pub fn guard(&self) -> &Guard {
        &self.guard
    }

    pub fn output(&self) -> &ControllerOutput {
        &self.out
    }

    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    pub fn fault(&self) -> u32 {
        self.fault
    }

    /// The joint state of the last successful read.
    pub fn last_state(&self) -> &JointState {
        &self.state
    }

    /// A dry run of the next cycle's heaviest pure computations, discarded: the controller's
    /// model at the last measured state ([`Controller::warm`]) and the HAL's own
    /// ([`Hal::warm`], the simulated Panda's physics). For the spin before a deadline
    /// (`[rt] warm-compute`). Changes nothing. RT-safe.
    pub fn warm(&mut self) {
        self.controller.warm(&self.state.q, &self.state.dq);
        self.hal.warm();
    }

    /// The lease holder shown in the state message (the lease lives on the non-RT side).
    pub fn set_lease_holder(&mut self, id: u64) {
        self.lease_holder = id;
    }

    /// The setpoint accounting the next state message carries (from `RtShared`). RT-safe.
    pub fn set_setpoint_counts(&mut self, c: SetpointCounts) {
        self.setpoints = c;
    }

    /// Reads this cycle's state (blocks only for a HAL that paces the loop). RT-safe.
    pub fn read(&mut self) -> Result<(), CycleError> {
        match self.hal.read() {
            Ok(s) => {
                // A sample with the last one's seq carries no new measurement (a frozen state
                // packet): it counts as a lost cycle for the guard's deadline policy, and 20 in
                // a row stop the robot (stale state, code 9) instead of the controller acting on
                // a stale state.
                self.stale_run = if s.seq == self.state.seq {
                    self.stale_run.saturating_add(1)
                } else {
                    0
                };
                self.state = s;
                Ok(())
            }
            Err(e) => {
                self.hal_errors += 1;
                Err(CycleError::Read(e))
            }
        }
    }

    /// Applies one command (after [`Cycle::read`], before [`Cycle::compute_and_write`]).
    /// Either the whole command takes effect or nothing changes. RT-safe.
    pub fn apply(&mut self, cmd: &RtCommand, events: &mut impl FnMut(RtEvent)) -> RtAck {
        let reason = self.apply_kind(&cmd.kind, events);
        RtAck {
            id: cmd.id,
            reason,
            robot_state: self.robot_state.code() as u32,
        }
    }

    fn apply_kind(
        &mut self,
        kind: &RtCommandKind,
        events: &mut impl FnMut(RtEvent),
    ) -> RefusalReason {
        use RobotState as S;
        match (*kind, self.robot_state) {
            (RtCommandKind::StartTask(_), S::Fault) => RefusalReason::Faulted,
            (RtCommandKind::StartTask(_), S::Running | S::Moving) => RefusalReason::WrongState,
            (RtCommandKind::Move(_), S::Fault) => RefusalReason::Faulted,
            (RtCommandKind::Move(_), S::Running | S::Moving) => RefusalReason::WrongState,
            (RtCommandKind::Move(req), _) => match self.controller.start_move(req) {
                Ok(()) => {
                    self.robot_state = S::Moving;
                    events(RtEvent::TaskStarted {
                        cycle: self.cycles,
                        task: osif_msgs::TaskId::Move.as_u32(),
                    });
                    RefusalReason::Accepted
                }
                Err(_) => RefusalReason::OutOfRange,
            },
            (RtCommandKind::StartTask(p), _) => match self.controller.start_task(p) {
                Ok(()) => {
                    self.robot_state = S::Running;
                    events(RtEvent::TaskStarted {
                        cycle: self.cycles,
                        task: p.kind.to_wire().as_u32(),
                    });
                    RefusalReason::Accepted
                }
                Err(_) => RefusalReason::OutOfRange,
            },
            (RtCommandKind::Stop, S::Running | S::Moving) => {
                self.controller.abort_task(AbortReason::Stopped);
                RefusalReason::Accepted
            }
            (RtCommandKind::Stop, _) => RefusalReason::Accepted,
            (
                RtCommandKind::Hold | RtCommandKind::LeaseLost | RtCommandKind::Shutdown,
                S::Fault,
            ) => RefusalReason::Accepted,
            // A move brakes to rest first (as fast as its limits allow), then holds: the
            // state becomes Holding when it has.
            (
                RtCommandKind::Hold | RtCommandKind::LeaseLost | RtCommandKind::Shutdown,
                S::Moving,
            ) => {
                self.controller.hold();
                RefusalReason::Accepted
            }
            (RtCommandKind::Hold | RtCommandKind::LeaseLost | RtCommandKind::Shutdown, _) => {
                self.controller.hold();
                self.robot_state = S::Holding;
                RefusalReason::Accepted
            }
            (RtCommandKind::Recover, S::Fault) => {
                if self.hal.recover().is_err() {
                    return RefusalReason::Faulted;
                }
                self.guard.recover();
                self.stale_run = 0;
                self.controller.reset_to(&self.state);
                self.robot_state = S::Idle;
                self.fault = 0;
                events(RtEvent::Recovered { cycle: self.cycles });
                RefusalReason::Accepted
            }
            // Not faulted: `recover` forgets the remembered free-space tare (a deliberate
            // payload change would otherwise be refused as tare-in-contact); a running task's
            // tare is left alone.
            (RtCommandKind::Recover, S::Running | S::Moving) => RefusalReason::Accepted,
            (RtCommandKind::Recover, _) => {
                self.controller.forget_tare();
                RefusalReason::Accepted
            }
            (RtCommandKind::SetReferences { f_imp_max, f_ref }, S::Running) => {
                match self.controller.set_references(f_imp_max, f_ref) {
                    Ok(()) => RefusalReason::Accepted,
                    Err(_) => RefusalReason::OutOfRange,
                }
            }
            (RtCommandKind::SetReferences { .. }, _) => RefusalReason::WrongState,
            (RtCommandKind::SetPayload { .. }, S::Fault) => RefusalReason::Faulted,
            (RtCommandKind::SetPayload { .. }, S::Running | S::Moving) => RefusalReason::WrongState,
            (RtCommandKind::SetPayload { mass_kg, com_m }, _) => {
                let part = RigidInertia::point_mass(mass_kg, Vector3::from(com_m));
                match self.controller.set_payload(part) {
                    Ok(()) => {
                        self.controller.forget_tare();
                        RefusalReason::Accepted
                    }
                    Err(_) => RefusalReason::OutOfRange,
                }
            }
            (
                RtCommandKind::Setpoint {
                    f_ref_imp, f_ref, ..
                },
                S::Running,
            ) => {
                // A one-field setpoint keeps the task's current value of the other field.
                let Some(current) = self.controller.task().map(|t| *t.params()) else {
                    return RefusalReason::WrongState;
                };
                let f_imp = f_ref_imp.unwrap_or(current.f_imp_max);
                let f_ref = f_ref.unwrap_or(current.f_ref);
                match self.controller.set_references(f_imp, f_ref) {
                    Ok(()) => RefusalReason::Accepted,
                    Err(_) => RefusalReason::WrongState,
                }
            }
            (RtCommandKind::Setpoint { .. }, _) => RefusalReason::WrongState,
        }
    }

    /// Controller → guard → write → state message. `missed_run` is the current run of missed
    /// deadlines (the guard's deadline policy; the guard adds the run of stale samples, see
    /// [`Cycle::read`]). RT-safe.
    pub fn compute_and_write(&mut self, missed_run: u32, events: &mut impl FnMut(RtEvent)) {
        self.cycles += 1;
        let input = ControllerInput {
            state: self.state,
            tau_written_prev: self.written,
        };
        let mut out = self.out;
        self.controller.step(&input, &mut out);
        self.out = out;
        if let Some(f) = out.fault {
            events(RtEvent::ControllerFault {
                cycle: self.cycles,
                code: f.to_wire().as_u32(),
            });
        }
        let g = self.guard.step(&GuardInput {
            q: self.state.q,
            dq: self.state.dq,
            tau: out.tau_cmd,
            tcp_speed: out.tcp_twist.fixed_rows::<3>(0).norm(),
            contact_force: out.f_hat.abs(),
            estimator_healthy: out.estimator_healthy,
            missed_run,
            stale_run: self.stale_run,
        });
        // The state machine follows the guard, the robot and the task.
        let robot_fault = self.hal.robot_fault();
        let fault = g
            .fault
            .map(ToWire::to_wire)
            .or(robot_fault.map(|_| FaultKind::RobotFault))
            .map(FaultKind::as_u32);
        if let Some(code) = fault {
            if self.robot_state != RobotState::Fault {
                self.robot_state = RobotState::Fault;
                self.fault = code;
                self.controller.abort_task(AbortReason::Fault);
                events(RtEvent::Fault {
                    cycle: self.cycles,
                    code,
                });
            }
        } else if self.robot_state == RobotState::Moving
            && out
                .motion
                .is_some_and(|m| m.phase == osif_control::moving::MovePhase::Finished)
        {
            self.robot_state = RobotState::Holding;
            events(RtEvent::TaskFinished {
                cycle: self.cycles,
                outcome: out
                    .motion
                    .and_then(|m| m.outcome)
                    .map_or(0, |o| o.to_wire().as_u32()),
            });
        } else if self.robot_state == RobotState::Running
            && out.task_outcome.is_some_and(|o| o != TaskOutcome::Running)
        {
            self.robot_state = RobotState::Holding;
            events(RtEvent::TaskFinished {
                cycle: self.cycles,
                outcome: out.task_outcome.map_or(0, |o| o.to_wire().as_u32()),
            });
        }
        if let (Some((d, applied)), n) = self.controller.tare_payload()
            && n != self.payloads_seen
        {
            self.payloads_seen = n;
            let o = &d.com_offset_m;
            events(RtEvent::PayloadDetected {
                cycle: self.cycles,
                mass_kg: d.mass_kg,
                com_offset_m: [o.x, o.y, o.z],
                applied: *applied,
            });
        }
        let phase = match out.motion {
            Some(m) => m.phase.to_wire().as_u32(),
            None => out.task_phase.to_wire().as_u32(),
        };
        if phase != self.last_phase {
            self.last_phase = phase;
            events(RtEvent::PhaseChanged {
                cycle: self.cycles,
                phase,
            });
        }
        if out.activity == osif_control::controller::ControlActivity::Task
            && out.axis.mode != self.last_mode
        {
            self.last_mode = out.axis.mode;
            events(RtEvent::ModeSwitched {
                cycle: self.cycles,
                force_mode: out.axis.mode == Mode::Force,
                f_hat: out.f_hat,
            });
        }
        self.written = g.tau;
        if self
            .hal
            .write(&TorqueCommand {
                seq: self.state.seq,
                tau: g.tau,
            })
            .is_err()
        {
            self.hal_errors += 1;
            events(RtEvent::HalError { cycle: self.cycles });
        }
        self.build_message();
    }

    /// The state message of the last cycle.
    pub fn message(&self) -> &StateV3 {
        &self.msg
    }

    fn build_message(&mut self) {
        let o = &self.out;
        let m = &mut self.msg;
        m.seq = self.cycles;
        m.wire_version = osif_msgs::WIRE_VERSION;
        m.daemon_instance_id = self.instance_id;
        m.time_s = self.state.time_s;
        m.q = self.state.q.into();
        m.dq = self.state.dq.into();
        m.tau_cmd = self.written.into();
        m.o_p_tcp = o.tcp_position.into();
        let q = UnitQuaternion::from_rotation_matrix(&o.tcp_rotation);
        m.o_q_tcp = [q.i, q.j, q.k, q.w];
        m.o_v_tcp = [o.tcp_twist[0], o.tcp_twist[1], o.tcp_twist[2]];
        m.o_omega_tcp = [o.tcp_twist[3], o.tcp_twist[4], o.tcp_twist[5]];
        m.f_ext_hat_o = o.wrench.into();
        m.f_tare_o = o.tare.into();
        m.f_hat = o.f_hat;
        m.alpha = o.axis.alpha;
        m.k_t = o.axis.k_t;
        m.d_t = o.axis.d_t;
        m.z_c_latched = o.axis.z_c;
        m.task_direction_o = o.task_direction.into();
        m.contact_point_o = o.contact_point.into();
        // The move's progress (NaN when the last activity was not a move).
        m.motion_progress = o.motion.map_or(f64::NAN, |s| s.progress);
        let payload = self.controller.added_payload();
        m.payload_mass_kg = payload.mass;
        m.payload_com_m = payload.com.into();
        m.tare_payload_kg = self
            .controller
            .wrench_tare()
            .payload_diagnosis()
            .map_or(f64::NAN, |d| d.mass_kg);
        match self.hal.ground_truth_wrench() {
            Some(w) => {
                m.f_ext_true_o = w;
                m.has_ground_truth = true;
            }
            None => m.has_ground_truth = false,
        }
        match self.hal.robot_status() {
            Some(st) => {
                m.robot_mode = st.mode.to_wire().as_u8();
                m.fci_version = u8::try_from(st.protocol_version).unwrap_or(u8::MAX);
                let pct = (st.command_success_rate * 100.0).round();
                m.command_success_pct = if pct.is_finite() {
                    pct.clamp(0.0, 100.0) as u8
                } else {
                    0
                };
            }
            None => {
                m.robot_mode = 0;
                m.fci_version = 0;
                m.command_success_pct = 0;
            }
        }
        m.robot_fault = self.hal.robot_fault().map_or(0, |f| f.to_wire().as_u8());
        m.lease_holder_id = self.lease_holder;
        m.cycles = self.cycles;
        m.missed_deadlines = self.timing.missed_deadlines;
        m.sdre_fallbacks = self.controller.sdre_fallbacks();
        m.robot_state = self.robot_state.code() as u32;
        let task = self.controller.task();
        if let Some(mv) = o.motion {
            // The current or last activity is a move (a task start forgets it).
            m.task_id = osif_msgs::TaskId::Move.as_u32();
            m.task_phase = mv.phase.to_wire().as_u32();
            // The outcome once it has ended (a contact stop knows its outcome while it
            // brakes: a client must not take a braking move for a finished one).
            m.task_outcome = if mv.phase == osif_control::moving::MovePhase::Finished {
                mv.outcome.map_or(0, |x| x.to_wire().as_u32())
            } else {
                0
            };
        } else {
            m.task_id = task.map(|t| t.params().kind).to_wire().as_u32();
            m.task_phase = o.task_phase.to_wire().as_u32();
            m.task_outcome = task.map_or(0, |t| t.outcome().to_wire().as_u32());
        }
        m.fault_code = self.fault;
        m.mode = o.axis.mode.to_wire().as_u32();
        m.longest_miss_run = self.timing.longest_miss_run;
        m.last_wake_latency_ns = u32::try_from(self.timing.last_wake_ns).unwrap_or(u32::MAX);
        m.last_compute_ns = u32::try_from(self.timing.last_compute_ns).unwrap_or(u32::MAX);
        m.max_compute_ns =
            u32::try_from(self.timing.compute.max_us() as u64 * 1000).unwrap_or(u32::MAX);
        m.phase_switches = self.controller.axis().counters().phase_switches;
        let sp = &self.setpoints;
        m.setpoints_received = sp.received;
        m.setpoints_applied = sp.applied;
        m.setpoints_refused = sp.refused;
        let (reason, field, seq) = sp.last_refusal;
        m.last_setpoint_refusal = reason;
        m.last_setpoint_refusal_field = u8::try_from(field).unwrap_or(0);
        m.last_setpoint_refused_seq = seq;
    }
}
