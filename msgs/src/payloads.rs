//! The `#[repr(C)]` payloads.
//!
//! Layout rules (checked by `tests/layout.rs`): fields are ordered 8-byte first, then 4-byte, then
//! 1-byte, and every struct ends with explicit `reserved` bytes where needed, so there is no
//! implicit padding anywhere and every size is a multiple of 8. Every bit pattern of the
//! daemon-bound payloads ([`CommandV2`], [`TaskParamsV2`], [`SetpointV1`]) is a valid value (they
//! hold no `bool` and no Rust enum), so a misbehaving client can write anything into them without
//! undefined behaviour on the daemon side. The daemon-written payloads ([`StateV3`], [`ReplyV1`])
//! carry a `bool` or two; only the daemon writes them.

use iceoryx2::prelude::ZeroCopySend;

use crate::codes::{
    CommandKind, DecodeError, DirectionFrame, FieldId, ModeCode, MoveInterpolation, MoveTarget,
    RefusalReason, RobotStateCode, TaskId,
};
use crate::{DOF, WIRE_VERSION};

/// Checks a payload's `wire_version` against this build's [`WIRE_VERSION`].
const fn check_version(found: u32) -> Result<(), DecodeError> {
    if found == WIRE_VERSION {
        Ok(())
    } else {
        Err(DecodeError::VersionMismatch {
            expected: WIRE_VERSION,
            found,
        })
    }
}

/// The daemon's telemetry, published on [`STATE_SERVICE`](crate::STATE_SERVICE) once per 1 ms
/// control cycle (from the RT thread, after the HAL write).
///
/// Units are SI; "O" is the robot base frame (`panda_link0`, z up); the TCP is the flange plus the
/// configured tool offset. Wrenches are `[fx, fy, fz, mx, my, mz]` (N, N m), the moment taken about
/// the TCP, expressed in O. Code fields are raw `u32`s: decode them with the accessor methods.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("osif::StateV3")]
pub struct StateV3 {
    /// Sequence number of this sample: 0 for the first sample a daemon instance publishes, +1 per
    /// sample. A gap means samples were overwritten before this subscriber read them.
    pub seq: u64,
    /// Random per daemon start (never 0): a change tells a client the daemon restarted (its lease
    /// and any task are gone).
    pub daemon_instance_id: u64,
    /// Controller time of this cycle since the daemon started, s (simulated time in simulation).
    pub time_s: f64,
    /// Measured joint positions, rad (joint 1 first).
    pub q: [f64; DOF],
    /// Measured joint velocities, rad/s.
    pub dq: [f64; DOF],
    /// Commanded joint torques after the safety guard (what was written to the HAL), N m. With the
    /// FCI convention this excludes gravity and friction compensation.
    pub tau_cmd: [f64; DOF],
    /// TCP position in O, m.
    pub o_p_tcp: [f64; 3],
    /// TCP orientation in O as a unit quaternion `[x, y, z, w]` (rotation from TCP frame to O).
    pub o_q_tcp: [f64; 4],
    /// TCP linear velocity in O, m/s.
    pub o_v_tcp: [f64; 3],
    /// TCP angular velocity in O, rad/s.
    pub o_omega_tcp: [f64; 3],
    /// Estimated external wrench the environment exerts on the robot, at the TCP, in O, after the
    /// tare has been subtracted; N and N m.
    pub f_ext_hat_o: [f64; 6],
    /// Tare wrench (the estimator's bias at the last tare, subtracted from `f_ext_hat_o`), at the
    /// TCP, in O; N and N m.
    pub f_tare_o: [f64; 6],
    /// Scalar contact force along the task axis, `-task_direction_o · f_ext_hat_o[0..3]` (the
    /// surface pushes the robot back), N; >= 0 when the robot presses on the surface.
    pub f_hat: f64,
    /// Fuzzy switching variable α in [0, 1] (dimensionless): 0 pure motion/impact, 1 pure contact.
    pub alpha: f64,
    /// Current (adapted) task-axis impedance stiffness K_t, N/m.
    pub k_t: f64,
    /// Current (adapted) task-axis impedance damping D_t, N s/m.
    pub d_t: f64,
    /// Estimated undeformed surface height z_c along the task axis (the coordinate along
    /// `-task_direction_o` in O; with the default direction the z coordinate), m, latched at the
    /// first switch to force mode of the current task; NaN when not latched. Read it with
    /// [`StateV3::z_c_latched`].
    pub z_c_latched: f64,
    /// Ground-truth external wrench at the TCP in O (simulation only), N and N m; meaningful only
    /// when `has_ground_truth` is true (all zero otherwise).
    pub f_ext_true_o: [f64; 6],
    /// Approach direction of the current (or last) task or move's contact axis, a unit vector in
    /// O; `(0, 0, -1)` (base -z) before any task. `f_hat`, `z_c_latched` and the task's travel are
    /// measured along it.
    pub task_direction_o: [f64; 3],
    /// The estimated undeformed surface point in O, m: the compliant reference at the current (or
    /// last) task's first switch to force mode, moved along the task axis to z_c; kept after the
    /// task ends, NaN (all three) from a task's start until its first switch. Read it with
    /// [`StateV3::contact_point`].
    pub contact_point_o: [f64; 3],
    /// Progress of the running move along its trajectory, 0..=1 (time fraction); NaN when no move
    /// runs.
    pub motion_progress: f64,
    /// Payload mass the controller's model carries (declared in the configuration, applied from
    /// a tare, or set with `SetPayload`), kg; 0 when none.
    pub payload_mass_kg: f64,
    /// That payload's centre of mass in the flange frame, m.
    pub payload_com_m: [f64; 3],
    /// Mass of the payload the last rejected tare diagnosed (a steady force along gravity in
    /// free space), kg; NaN when the last tare diagnosed none.
    pub tare_payload_kg: f64,
    /// Client id of the lease holder, 0 when nobody holds the lease.
    pub lease_holder_id: u64,
    /// Control cycles executed since the daemon started.
    pub cycles: u64,
    /// Cycles that missed their deadline since the daemon started.
    pub missed_deadlines: u64,
    /// Times the force law fell back from the SDRE solution (unsolvable or guarded out) since the
    /// daemon started.
    pub sdre_fallbacks: u64,
    /// `seq` of the most recently refused setpoint sample (0: none refused since the daemon
    /// started); its reason is `last_setpoint_refusal`, its field `last_setpoint_refusal_field`.
    pub last_setpoint_refused_seq: u64,
    /// [`WIRE_VERSION`] of the daemon that wrote this sample.
    pub wire_version: u32,
    /// Robot state, a [`RobotStateCode`] code; read it with [`StateV3::robot_state`].
    pub robot_state: u32,
    /// Current (or last) task, a [`TaskId`] code; read it with [`StateV3::task`].
    pub task_id: u32,
    /// Phase of the current task; the codes are defined by osif-control's task module (0 when no
    /// task runs).
    pub task_phase: u32,
    /// Outcome or abort reason of the current/last task; the codes are defined by osif-control's
    /// task module (0 while running or when no task ran).
    pub task_outcome: u32,
    /// Latched safety fault, 0 for none; the codes are defined by osif-control's safety guard.
    pub fault_code: u32,
    /// High-level control mode, a [`ModeCode`] code; read it with [`StateV3::mode`].
    pub mode: u32,
    /// Longest run of consecutive missed deadlines since the daemon started, cycles.
    pub longest_miss_run: u32,
    /// Wake-up latency of this cycle (actual minus scheduled wake time), ns.
    pub last_wake_latency_ns: u32,
    /// Compute time of the previous cycle (read HAL to publish), ns.
    pub last_compute_ns: u32,
    /// Largest compute time since the daemon started, ns.
    pub max_compute_ns: u32,
    /// Impact↔force mode switches in the current task.
    pub phase_switches: u32,
    /// Setpoint samples the daemon received on the setpoint service since it started (any
    /// publisher, valid or not). `received - applied - refused` were superseded by a newer valid
    /// sample before the RT thread took them (last value wins).
    pub setpoints_received: u32,
    /// Setpoint samples applied to the running task.
    pub setpoints_applied: u32,
    /// Setpoint samples refused (bad content, no or wrong lease, old `seq`, no task running).
    pub setpoints_refused: u32,
    /// Why the most recent refused setpoint was refused, a [`RefusalReason`] code
    /// (`Accepted` = 0 while none was refused); read it with
    /// [`StateV3::last_setpoint_refusal`].
    pub last_setpoint_refusal: u32,
    /// Whether `f_ext_true_o` carries a ground truth (simulation HAL).
    pub has_ground_truth: bool,
    /// The mode of the robot's own controller, for a HAL over a real robot (Franka): 0 = not
    /// reported, 1 other, 2 idle, 3 move, 4 guiding, 5 reflex, 6 user stopped, 7 automatic
    /// error recovery (libfranka's `RobotMode` + 1; [`robot_mode_name`](crate::robot_mode_name)).
    /// These four bytes were `reserved` (zero) before: an older daemon reports "not reported".
    pub robot_mode: u8,
    /// The robot's control-protocol version (Franka FCI: 10 FR3, 5 Panda); 0 = not reported.
    pub fci_version: u8,
    /// The robot's command success rate over its last 100 cycles, percent (0..=100; libfranka's
    /// `control_command_success_rate`); meaningful only when `robot_mode` != 0.
    pub command_success_pct: u8,
    /// What the robot (HAL) reported with fault code 7: 0 none, else
    /// [`robot_fault_name`](crate::robot_fault_name) (e.g. 4 communication constraints
    /// violation, 3 reflex, 6 disconnected).
    pub robot_fault: u8,
    /// The field at fault in the most recent refused setpoint, a [`FieldId`] code (0: none).
    pub last_setpoint_refusal_field: u8,
    /// Always zero; keeps the size a multiple of 8 without implicit padding.
    pub reserved: [u8; 2],
}

impl StateV3 {
    /// All fields zero (`z_c_latched` = 0.0, quaternion all zero): a placeholder, not a
    /// meaningful state. Prefer [`StateV3::default`].
    #[must_use]
    pub const fn zeroed() -> Self {
        Self {
            seq: 0,
            daemon_instance_id: 0,
            time_s: 0.0,
            q: [0.0; DOF],
            dq: [0.0; DOF],
            tau_cmd: [0.0; DOF],
            o_p_tcp: [0.0; 3],
            o_q_tcp: [0.0; 4],
            o_v_tcp: [0.0; 3],
            o_omega_tcp: [0.0; 3],
            f_ext_hat_o: [0.0; 6],
            f_tare_o: [0.0; 6],
            f_hat: 0.0,
            alpha: 0.0,
            k_t: 0.0,
            d_t: 0.0,
            z_c_latched: 0.0,
            f_ext_true_o: [0.0; 6],
            task_direction_o: [0.0; 3],
            contact_point_o: [0.0; 3],
            motion_progress: 0.0,
            payload_mass_kg: 0.0,
            payload_com_m: [0.0; 3],
            tare_payload_kg: 0.0,
            lease_holder_id: 0,
            cycles: 0,
            missed_deadlines: 0,
            sdre_fallbacks: 0,
            last_setpoint_refused_seq: 0,
            wire_version: 0,
            robot_state: 0,
            task_id: 0,
            task_phase: 0,
            task_outcome: 0,
            fault_code: 0,
            mode: 0,
            longest_miss_run: 0,
            last_wake_latency_ns: 0,
            last_compute_ns: 0,
            max_compute_ns: 0,
            phase_switches: 0,
            setpoints_received: 0,
            setpoints_applied: 0,
            setpoints_refused: 0,
            last_setpoint_refusal: 0,
            has_ground_truth: false,
            robot_mode: 0,
            fci_version: 0,
            command_success_pct: 0,
            robot_fault: 0,
            last_setpoint_refusal_field: 0,
            reserved: [0; 2],
        }
    }

    /// A well-formed initial state: zeros, identity orientation, `z_c_latched` NaN (not latched),
    /// `wire_version` = [`WIRE_VERSION`], robot idle, no task, impact mode.
    #[must_use]
    pub const fn new() -> Self {
        let mut s = Self::zeroed();
        s.o_q_tcp = [0.0, 0.0, 0.0, 1.0];
        s.z_c_latched = f64::NAN;
        s.task_direction_o = [0.0, 0.0, -1.0];
        s.contact_point_o = [f64::NAN; 3];
        s.motion_progress = f64::NAN;
        s.tare_payload_kg = f64::NAN;
        s.wire_version = WIRE_VERSION;
        s
    }

    /// Checks `wire_version` against this build's [`WIRE_VERSION`].
    pub const fn check_version(&self) -> Result<(), DecodeError> {
        check_version(self.wire_version)
    }

    /// Decodes [`StateV3::robot_state`].
    pub const fn robot_state(&self) -> Result<RobotStateCode, DecodeError> {
        match RobotStateCode::from_u32(self.robot_state) {
            Some(v) => Ok(v),
            None => Err(DecodeError::UnknownRobotState(self.robot_state)),
        }
    }

    /// Decodes [`StateV3::task_id`].
    pub const fn task(&self) -> Result<TaskId, DecodeError> {
        match TaskId::from_u32(self.task_id) {
            Some(v) => Ok(v),
            None => Err(DecodeError::UnknownTaskId(self.task_id)),
        }
    }

    /// Decodes [`StateV3::mode`].
    pub const fn mode(&self) -> Result<ModeCode, DecodeError> {
        match ModeCode::from_u32(self.mode) {
            Some(v) => Ok(v),
            None => Err(DecodeError::UnknownMode(self.mode)),
        }
    }

    /// The latched surface height z_c in O, m; `None` when not latched (NaN on the wire; any
    /// non-finite value reads as not latched).
    #[must_use]
    pub const fn z_c_latched(&self) -> Option<f64> {
        if self.z_c_latched.is_finite() {
            Some(self.z_c_latched)
        } else {
            None
        }
    }

    /// The latched surface point in O, m; `None` when not latched (any non-finite coordinate).
    #[must_use]
    pub const fn contact_point(&self) -> Option<[f64; 3]> {
        let p = self.contact_point_o;
        if p[0].is_finite() && p[1].is_finite() && p[2].is_finite() {
            Some(p)
        } else {
            None
        }
    }

    /// The running move's progress 0..=1, `None` when no move runs.
    #[must_use]
    pub const fn motion_progress(&self) -> Option<f64> {
        if self.motion_progress.is_finite() {
            Some(self.motion_progress)
        } else {
            None
        }
    }

    /// The payload mass the last rejected tare diagnosed, kg; `None` when it diagnosed none.
    #[must_use]
    pub const fn tare_payload(&self) -> Option<f64> {
        if self.tare_payload_kg.is_finite() {
            Some(self.tare_payload_kg)
        } else {
            None
        }
    }

    /// The contact force along the task direction from the ground truth, N (pressing >= 0, as
    /// `f_hat`), when the HAL provides one.
    #[must_use]
    pub const fn true_axis_force(&self) -> Option<f64> {
        if self.has_ground_truth {
            let f = self.f_ext_true_o;
            let d = self.task_direction_o;
            Some(-(f[0] * d[0] + f[1] * d[1] + f[2] * d[2]))
        } else {
            None
        }
    }

    /// The TCP's coordinate along the task axis, `-d · p` (m): its "height" for the task (the
    /// z coordinate for the default direction, base -z).
    #[must_use]
    pub const fn axis_position(&self) -> f64 {
        let d = self.task_direction_o;
        let p = self.o_p_tcp;
        -(d[0] * p[0] + d[1] * p[1] + d[2] * p[2])
    }

    /// The ground-truth wrench in O (N, N m) when the HAL provides one.
    #[must_use]
    pub const fn ground_truth(&self) -> Option<[f64; 6]> {
        if self.has_ground_truth {
            Some(self.f_ext_true_o)
        } else {
            None
        }
    }

    /// Why the most recent refused setpoint was refused and which field, `None` while none was
    /// refused (or the reason code is unknown to this build).
    #[must_use]
    pub const fn last_setpoint_refusal(&self) -> Option<(RefusalReason, FieldId)> {
        match (
            RefusalReason::from_u32(self.last_setpoint_refusal),
            FieldId::from_u32(self.last_setpoint_refusal_field as u32),
        ) {
            (Some(r), Some(f)) if !r.is_accepted() => Some((r, f)),
            _ => None,
        }
    }

    /// The lease holder's client id, `None` when nobody holds the lease.
    #[must_use]
    pub const fn lease_holder(&self) -> Option<u64> {
        if self.lease_holder_id == 0 {
            None
        } else {
            Some(self.lease_holder_id)
        }
    }
}

impl Default for StateV3 {
    /// Same as [`StateV3::new`].
    fn default() -> Self {
        Self::new()
    }
}

/// A latest-value force setpoint, published by the lease holder on
/// [`SETPOINT_SERVICE`](crate::SETPOINT_SERVICE) while a task runs (last value wins).
///
/// Only the fields whose bit is set in `valid_mask` are applied; the others are ignored (and may
/// be anything, NaN included). The daemon applies a setpoint only if `lease_token` is the current
/// lease's token and `seq` is newer than the last applied one, and only after
/// [`SetpointV1::validate`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("osif::SetpointV1")]
pub struct SetpointV1 {
    /// The token of the publisher's lease (from [`ReplyV1::lease_token`]).
    pub lease_token: u64,
    /// Publisher's sequence number, increasing; the daemon ignores a `seq` not greater than the
    /// last one it applied for this lease.
    pub seq: u64,
    /// New impact force limit f_ref_imp (eq. 30), N; applied when
    /// [`SetpointV1::F_REF_IMP_VALID`] is set.
    pub f_ref_imp: f64,
    /// New force-control reference f_ref, N (pressing, >= 0 convention of `StateV3::f_hat`);
    /// applied when [`SetpointV1::F_REF_VALID`] is set.
    pub f_ref: f64,
    /// Which fields are meant: a bit set of [`SetpointV1::F_REF_IMP_VALID`] and
    /// [`SetpointV1::F_REF_VALID`]; unknown bits and an empty mask are refused.
    pub valid_mask: u32,
    /// [`WIRE_VERSION`] of the publisher.
    pub wire_version: u32,
}

impl SetpointV1 {
    /// `valid_mask` bit: `f_ref_imp` is meant.
    pub const F_REF_IMP_VALID: u32 = 1 << 0;
    /// `valid_mask` bit: `f_ref` is meant.
    pub const F_REF_VALID: u32 = 1 << 1;
    /// Every bit this version defines.
    pub const KNOWN_BITS: u32 = Self::F_REF_IMP_VALID | Self::F_REF_VALID;

    /// All fields zero (an empty mask: not a valid setpoint).
    #[must_use]
    pub const fn zeroed() -> Self {
        Self {
            lease_token: 0,
            seq: 0,
            f_ref_imp: 0.0,
            f_ref: 0.0,
            valid_mask: 0,
            wire_version: 0,
        }
    }

    /// A setpoint carrying whichever of `f_ref_imp` / `f_ref` (N) is `Some`, with
    /// `wire_version` = [`WIRE_VERSION`]. Unset values are written as NaN.
    #[must_use]
    pub const fn new(
        lease_token: u64,
        seq: u64,
        f_ref_imp: Option<f64>,
        f_ref: Option<f64>,
    ) -> Self {
        let mut s = Self::zeroed();
        s.lease_token = lease_token;
        s.seq = seq;
        s.wire_version = WIRE_VERSION;
        s.f_ref_imp = f64::NAN;
        s.f_ref = f64::NAN;
        if let Some(v) = f_ref_imp {
            s.f_ref_imp = v;
            s.valid_mask |= Self::F_REF_IMP_VALID;
        }
        if let Some(v) = f_ref {
            s.f_ref = v;
            s.valid_mask |= Self::F_REF_VALID;
        }
        s
    }

    /// Checks `wire_version` against this build's [`WIRE_VERSION`].
    pub const fn check_version(&self) -> Result<(), DecodeError> {
        check_version(self.wire_version)
    }

    /// `f_ref_imp` if its valid bit is set (not validated).
    #[must_use]
    pub const fn f_ref_imp(&self) -> Option<f64> {
        if self.valid_mask & Self::F_REF_IMP_VALID != 0 {
            Some(self.f_ref_imp)
        } else {
            None
        }
    }

    /// `f_ref` if its valid bit is set (not validated).
    #[must_use]
    pub const fn f_ref(&self) -> Option<f64> {
        if self.valid_mask & Self::F_REF_VALID != 0 {
            Some(self.f_ref)
        } else {
            None
        }
    }
}

impl Default for SetpointV1 {
    /// Same as [`SetpointV1::zeroed`].
    fn default() -> Self {
        Self::zeroed()
    }
}

/// Task parameters, the parameter block of [`CommandV2`] (used by `StartProbe`, `StartAssemble`
/// and, for `f_imp_max`/`f_ref` only, `SetSetpoint`). Validate with
/// [`TaskParamsV2::validate_probe`] / [`TaskParamsV2::validate_assemble`] /
/// [`TaskParamsV2::validate_setpoint`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("osif::TaskParamsV2")]
pub struct TaskParamsV2 {
    /// Impact force limit f_ref_imp of the impact law (eq. 30), N; > 0. (For `SetSetpoint`: the
    /// new f_ref_imp.)
    pub f_imp_max: f64,
    /// Force-control reference f_ref along the task axis, N (pressing >= 0, as `StateV3::f_hat`).
    pub f_ref: f64,
    /// Time to hold f_ref after the force has settled, s; >= 0.
    pub hold_s: f64,
    /// Maximum travel along the approach direction (-z in O) without contact before the task
    /// aborts, m; > 0.
    pub max_travel_m: f64,
    /// Time limit of the whole task, s; > 0.
    pub timeout_s: f64,
    /// Assemble: insertion depth below the first contact, m, > 0. Probe: must be 0.
    pub depth_m: f64,
    /// Approach direction, a unit vector (accepted within 1e-3 of unit length; the daemon
    /// normalises it): in O when `direction_frame` is [`DirectionFrame::Base`], in the TCP frame
    /// at the task's start when [`DirectionFrame::Tool`] (`(0, 0, 1)` is the TCP's z axis). Base
    /// -z is `(0, 0, -1)`.
    pub direction: [f64; 3],
    /// Free-space clearance: the caller declares that no contact is possible within this distance
    /// of the start along the direction, which is crossed at the clearance speed before the
    /// impact-controlled approach; m, >= 0 (0: none), and less than `max_travel_m`. A force above
    /// the contact threshold while crossing it stops the task (`unexpected-contact`).
    pub clear_m: f64,
    /// The frame of `direction`, a [`DirectionFrame`] code.
    pub direction_frame: u32,
    /// The stiffest surface this task may meet, K_e,max, N/m: the impact-model approach chooses
    /// its speed for it; 0 = the daemon's `[controller.impact] k-e-max`, else within
    /// [`TaskLimits::k_e_max`](crate::TaskLimits). An integer (N/m is finer than any surface is
    /// known) in what were the block's four reserved bytes, so the layout is unchanged.
    pub k_e_max_n_per_m: u32,
}

impl TaskParamsV2 {
    /// All fields zero (not valid for any task).
    #[must_use]
    pub const fn zeroed() -> Self {
        Self {
            f_imp_max: 0.0,
            f_ref: 0.0,
            hold_s: 0.0,
            max_travel_m: 0.0,
            timeout_s: 0.0,
            depth_m: 0.0,
            direction: [0.0; 3],
            clear_m: 0.0,
            direction_frame: 0,
            k_e_max_n_per_m: 0,
        }
    }

    /// All fields zero but the direction, base -z (the start of a literal:
    /// `TaskParamsV2 { f_ref: 30.0, .., ..TaskParamsV2::base_down() }`).
    #[must_use]
    pub const fn base_down() -> Self {
        let mut p = Self::zeroed();
        p.direction = Self::BASE_DOWN;
        p
    }

    /// Base -z, the direction of every task before the wire carried one.
    pub const BASE_DOWN: [f64; 3] = [0.0, 0.0, -1.0];

    /// Decodes [`TaskParamsV2::direction_frame`].
    #[must_use]
    pub const fn frame(&self) -> Option<DirectionFrame> {
        DirectionFrame::from_u32(self.direction_frame)
    }
}

impl Default for TaskParamsV2 {
    /// Same as [`TaskParamsV2::zeroed`].
    fn default() -> Self {
        Self::zeroed()
    }
}

/// A move's target and options, the motion block of [`CommandV2`] (used by `Move`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("osif::MoveParamsV1")]
pub struct MoveParamsV1 {
    /// Target joint positions, rad (`target` = [`MoveTarget::Joints`]).
    pub q: [f64; DOF],
    /// Target TCP position in O, m (`target` = `Pose` or `Position`).
    pub o_p: [f64; 3],
    /// Target TCP orientation in O, a unit quaternion `[x, y, z, w]` (`target` = `Pose`; accepted
    /// within 1e-3 of unit norm and normalised).
    pub o_q: [f64; 4],
    /// Fraction of the configured velocity, acceleration and jerk limits, (0, 1].
    pub velocity_scale: f64,
    /// Unexpected-contact threshold: a tared estimated force above it stops the move and holds,
    /// N; 0 = the configured default.
    pub contact_force_n: f64,
    /// What the target is, a [`MoveTarget`] code.
    pub target: u32,
    /// How to interpolate, a [`MoveInterpolation`] code.
    pub interpolation: u32,
}

impl MoveParamsV1 {
    /// All fields zero (not a valid move).
    #[must_use]
    pub const fn zeroed() -> Self {
        Self {
            q: [0.0; DOF],
            o_p: [0.0; 3],
            o_q: [0.0; 4],
            velocity_scale: 0.0,
            contact_force_n: 0.0,
            target: 0,
            interpolation: 0,
        }
    }

    /// Decodes [`MoveParamsV1::target`].
    #[must_use]
    pub const fn target(&self) -> Option<MoveTarget> {
        MoveTarget::from_u32(self.target)
    }

    /// Decodes [`MoveParamsV1::interpolation`].
    #[must_use]
    pub const fn interpolation(&self) -> Option<MoveInterpolation> {
        MoveInterpolation::from_u32(self.interpolation)
    }
}

impl Default for MoveParamsV1 {
    /// Same as [`MoveParamsV1::zeroed`].
    fn default() -> Self {
        Self::zeroed()
    }
}

/// A payload carried at the flange, the payload block of [`CommandV2`] (used by `SetPayload`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("osif::PayloadV1")]
pub struct PayloadV1 {
    /// Mass, kg, 0 ..= the robot's rated payload (0 removes it).
    pub mass_kg: f64,
    /// Centre of mass in the flange frame, m (each within 0.3 m).
    pub com_m: [f64; 3],
}

impl PayloadV1 {
    /// No payload.
    #[must_use]
    pub const fn zeroed() -> Self {
        Self {
            mass_kg: 0.0,
            com_m: [0.0; 3],
        }
    }
}

impl Default for PayloadV1 {
    /// Same as [`PayloadV1::zeroed`].
    fn default() -> Self {
        Self::zeroed()
    }
}

/// A request on [`COMMAND_SERVICE`](crate::COMMAND_SERVICE); the daemon answers each with one
/// [`ReplyV1`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("osif::CommandV2")]
pub struct CommandV2 {
    /// The client's id: random per client process, never 0 (0 means "nobody" in
    /// [`StateV3::lease_holder_id`]).
    pub client_id: u64,
    /// The client's lease token (0 when it holds none); required by every kind for which
    /// [`CommandKind::needs_lease`] is true.
    pub lease_token: u64,
    /// The client's request sequence number, echoed in [`ReplyV1::request_seq`].
    pub request_seq: u64,
    /// Parameters; meaningful for `StartProbe`, `StartAssemble` and `SetSetpoint`, ignored (write
    /// zeros) otherwise.
    pub params: TaskParamsV2,
    /// The move; meaningful for `Move` only (write zeros otherwise).
    pub motion: MoveParamsV1,
    /// The payload; meaningful for `SetPayload` only (write zeros otherwise).
    pub payload: PayloadV1,
    /// What to do, a [`CommandKind`] code; read it with [`CommandV2::kind`].
    pub kind: u32,
    /// [`WIRE_VERSION`] of the client; a mismatch is refused with `VersionMismatch`.
    pub wire_version: u32,
}

impl CommandV2 {
    /// All fields zero (kind 0 is not a command).
    #[must_use]
    pub const fn zeroed() -> Self {
        Self {
            client_id: 0,
            lease_token: 0,
            request_seq: 0,
            params: TaskParamsV2::zeroed(),
            motion: MoveParamsV1::zeroed(),
            payload: PayloadV1::zeroed(),
            kind: 0,
            wire_version: 0,
        }
    }

    /// A command of `kind` with zero parameters and `wire_version` = [`WIRE_VERSION`].
    #[must_use]
    pub const fn new(
        kind: CommandKind,
        client_id: u64,
        lease_token: u64,
        request_seq: u64,
    ) -> Self {
        Self {
            client_id,
            lease_token,
            request_seq,
            params: TaskParamsV2::zeroed(),
            motion: MoveParamsV1::zeroed(),
            payload: PayloadV1::zeroed(),
            kind: kind.as_u32(),
            wire_version: WIRE_VERSION,
        }
    }

    /// The same command with `params`.
    #[must_use]
    pub const fn with_params(mut self, params: TaskParamsV2) -> Self {
        self.params = params;
        self
    }

    /// The same command with the move `motion`.
    #[must_use]
    pub const fn with_motion(mut self, motion: MoveParamsV1) -> Self {
        self.motion = motion;
        self
    }

    /// The same command with `payload`.
    #[must_use]
    pub const fn with_payload(mut self, payload: PayloadV1) -> Self {
        self.payload = payload;
        self
    }

    /// Decodes [`CommandV2::kind`].
    pub const fn kind(&self) -> Result<CommandKind, DecodeError> {
        match CommandKind::from_u32(self.kind) {
            Some(v) => Ok(v),
            None => Err(DecodeError::UnknownCommandKind(self.kind)),
        }
    }

    /// Checks `wire_version` against this build's [`WIRE_VERSION`].
    pub const fn check_version(&self) -> Result<(), DecodeError> {
        check_version(self.wire_version)
    }

    /// Version check, then kind: the daemon's first step on every request. Map an error to the
    /// reply with [`DecodeError::refusal`].
    pub const fn decode(&self) -> Result<CommandKind, DecodeError> {
        if let Err(e) = self.check_version() {
            return Err(e);
        }
        self.kind()
    }
}

impl Default for CommandV2 {
    /// Same as [`CommandV2::zeroed`].
    fn default() -> Self {
        Self::zeroed()
    }
}

/// The daemon's response to one [`CommandV2`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("osif::ReplyV1")]
pub struct ReplyV1 {
    /// [`CommandV2::request_seq`] of the request this answers.
    pub request_seq: u64,
    /// The lease token the client must use: granted by `AcquireLease`, kept by `RenewLease`; 0
    /// when the client holds no lease (after `ReleaseLease`, or on refusal).
    pub lease_token: u64,
    /// Remaining lifetime of the client's lease when the reply was sent, ms (0 when no lease).
    /// Renew well before it elapses.
    pub lease_expires_in_ms: u64,
    /// The daemon's instance id (as [`StateV3::daemon_instance_id`]).
    pub daemon_instance_id: u64,
    /// Why the command was refused, a [`RefusalReason`] code (0 = accepted); read it with
    /// [`ReplyV1::reason`].
    pub reason: u32,
    /// The field a `NotFinite`/`OutOfRange` refusal is about, a [`FieldId`] code (0 = none); read
    /// it with [`ReplyV1::field`].
    pub field: u32,
    /// Robot state after handling the command, a [`RobotStateCode`] code; read it with
    /// [`ReplyV1::robot_state`].
    pub robot_state: u32,
    /// [`WIRE_VERSION`] of the daemon.
    pub wire_version: u32,
    /// Whether the command was accepted; always equal to `reason == 0`.
    pub accepted: bool,
    /// Always zero; keeps the size a multiple of 8 without implicit padding.
    pub reserved: [u8; 7],
}

impl ReplyV1 {
    /// All fields zero: a placeholder only (its `reason` reads as `Accepted` while `accepted` is
    /// false; build real replies with [`ReplyV1::accept`] / [`ReplyV1::refuse`]).
    #[must_use]
    pub const fn zeroed() -> Self {
        Self {
            request_seq: 0,
            lease_token: 0,
            lease_expires_in_ms: 0,
            daemon_instance_id: 0,
            reason: 0,
            field: 0,
            robot_state: 0,
            wire_version: 0,
            accepted: false,
            reserved: [0; 7],
        }
    }

    /// An acceptance of the request with `request_seq` (no lease; add one with
    /// [`ReplyV1::with_lease`]).
    #[must_use]
    pub const fn accept(
        request_seq: u64,
        daemon_instance_id: u64,
        robot_state: RobotStateCode,
    ) -> Self {
        let mut r = Self::zeroed();
        r.request_seq = request_seq;
        r.daemon_instance_id = daemon_instance_id;
        r.robot_state = robot_state.as_u32();
        r.wire_version = WIRE_VERSION;
        r.accepted = true;
        r
    }

    /// A refusal of the request with `request_seq` for `reason`, about `field`.
    /// `RefusalReason::Accepted` here produces an acceptance (so `accepted == (reason == 0)`
    /// always holds).
    #[must_use]
    pub const fn refuse(
        request_seq: u64,
        reason: RefusalReason,
        field: FieldId,
        daemon_instance_id: u64,
        robot_state: RobotStateCode,
    ) -> Self {
        let mut r = Self::accept(request_seq, daemon_instance_id, robot_state);
        r.reason = reason.as_u32();
        r.field = field.as_u32();
        r.accepted = reason.is_accepted();
        r
    }

    /// The same reply granting/confirming the lease `token`, valid for `expires_in_ms` ms.
    #[must_use]
    pub const fn with_lease(mut self, token: u64, expires_in_ms: u64) -> Self {
        self.lease_token = token;
        self.lease_expires_in_ms = expires_in_ms;
        self
    }

    /// Checks `wire_version` against this build's [`WIRE_VERSION`].
    pub const fn check_version(&self) -> Result<(), DecodeError> {
        check_version(self.wire_version)
    }

    /// Decodes [`ReplyV1::reason`].
    pub const fn reason(&self) -> Result<RefusalReason, DecodeError> {
        match RefusalReason::from_u32(self.reason) {
            Some(v) => Ok(v),
            None => Err(DecodeError::UnknownRefusalReason(self.reason)),
        }
    }

    /// Decodes [`ReplyV1::field`].
    pub const fn field(&self) -> Result<FieldId, DecodeError> {
        match FieldId::from_u32(self.field) {
            Some(v) => Ok(v),
            None => Err(DecodeError::UnknownFieldId(self.field)),
        }
    }

    /// Decodes [`ReplyV1::robot_state`].
    pub const fn robot_state(&self) -> Result<RobotStateCode, DecodeError> {
        match RobotStateCode::from_u32(self.robot_state) {
            Some(v) => Ok(v),
            None => Err(DecodeError::UnknownRobotState(self.robot_state)),
        }
    }
}

impl Default for ReplyV1 {
    /// Same as [`ReplyV1::zeroed`].
    fn default() -> Self {
        Self::zeroed()
    }
}
