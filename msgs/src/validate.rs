//! Pure, allocation-free validation of the daemon-bound payloads.
//!
//! Fields are checked in declaration order (a move's `target` first: it decides which fields are
//! meant); for each field first finiteness (`NotFinite`), then the range (`OutOfRange`). The first failing field is reported, with its [`FieldId`]. Every
//! comparison is written so that a NaN limit refuses instead of accepting.

use crate::codes::{CommandKind, FieldId, MoveTarget, RefusalReason};
use crate::payloads::{CommandV2, MoveParamsV1, PayloadV1, SetpointV1, TaskParamsV2};

/// How far from unit length a direction or a quaternion may be (the daemon normalises).
pub const UNIT_TOLERANCE: f64 = 1e-3;
/// The move's unexpected-contact threshold when not the default (0), N.
pub const CONTACT_FORCE_RANGE: [f64; 2] = [1.0, 100.0];
/// A TCP position target's coordinates, m: far beyond the arm's reach (the daemon checks the
/// reachable workspace).
pub const POSITION_RANGE: [f64; 2] = [-2.0, 2.0];
/// A joint target's values, rad: beyond any joint's range (the daemon checks the joint limits).
pub const JOINT_RANGE: [f64; 2] = [-7.0, 7.0];
/// The payload mass, kg: up to the Panda's rated 3 kg.
pub const PAYLOAD_MASS_RANGE: [f64; 2] = [0.0, 3.0];
/// Each coordinate of the payload's centre of mass in the flange frame, m.
pub const PAYLOAD_COM_RANGE: [f64; 2] = [-0.3, 0.3];
/// A task's stiffest expected surface when not the default (0), N/m: the range of the
/// controller's `[controller.impact] k-e-max` (a sponge to steel through the arm's own
/// compliance).
pub const K_E_MAX_RANGE: [u32; 2] = [100, 10_000_000];

/// A refusal: why, and which field (or [`FieldId::None`]). This is what [`ReplyV1::refuse`]
/// takes.
///
/// [`ReplyV1::refuse`]: crate::ReplyV1::refuse
pub type Refusal = (RefusalReason, FieldId);

/// The ranges these validators check against: the daemon's `[tasks]` table, one type shared
/// with the controller's own task validation (defined in osif-params, below both crates).
pub use osif_params::TaskLimits;

/// `v` in `[range[0], range[1]]` (a NaN bound refuses).
const fn within(v: f64, range: [f64; 2], field: FieldId) -> Result<(), Refusal> {
    if !v.is_finite() {
        return Err((RefusalReason::NotFinite, field));
    }
    if v >= range[0] && v <= range[1] {
        Ok(())
    } else {
        Err((RefusalReason::OutOfRange, field))
    }
}

/// Each of `v` in `range` (finite first).
const fn all_within<const N: usize>(
    v: &[f64; N],
    range: [f64; 2],
    field: FieldId,
) -> Result<(), Refusal> {
    let mut i = 0;
    while i < N {
        if let Err(e) = within(v[i], range, field) {
            return Err(e);
        }
        i += 1;
    }
    Ok(())
}

/// `v` finite and of unit length within [`UNIT_TOLERANCE`].
const fn unit<const N: usize>(v: &[f64; N], field: FieldId) -> Result<(), Refusal> {
    let mut i = 0;
    let mut n2 = 0.0;
    while i < N {
        if !v[i].is_finite() {
            return Err((RefusalReason::NotFinite, field));
        }
        n2 += v[i] * v[i];
        i += 1;
    }
    // |v|² within (1 ± tol)² ⇔ |v| within 1 ± tol.
    let lo = (1.0 - UNIT_TOLERANCE) * (1.0 - UNIT_TOLERANCE);
    let hi = (1.0 + UNIT_TOLERANCE) * (1.0 + UNIT_TOLERANCE);
    if n2 >= lo && n2 <= hi {
        Ok(())
    } else {
        Err((RefusalReason::OutOfRange, field))
    }
}

/// `?` for `const fn`.
macro_rules! check {
    ($e:expr) => {
        if let Err(e) = $e {
            return Err(e);
        }
    };
}

impl TaskParamsV2 {
    /// The fields both tasks share, in declaration order (f_imp_max .. timeout_s).
    const fn validate_common(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(within(self.f_imp_max, limits.f_imp_max, FieldId::FImpMax));
        check!(within(self.f_ref, limits.f_ref, FieldId::FRef));
        check!(within(self.hold_s, limits.hold_s, FieldId::HoldS));
        check!(within(
            self.max_travel_m,
            limits.max_travel_m,
            FieldId::MaxTravelM
        ));
        check!(within(self.timeout_s, limits.timeout_s, FieldId::TimeoutS));
        Ok(())
    }

    /// The axis fields both tasks share, after `depth_m` (direction, clear_m, direction_frame,
    /// k_e_max_n_per_m: 0 or in [`K_E_MAX_RANGE`]).
    const fn validate_axis(&self) -> Result<(), Refusal> {
        check!(unit(&self.direction, FieldId::Direction));
        // The clearance is crossed before the approach: it must leave some travel to find the
        // surface in.
        if !self.clear_m.is_finite() {
            return Err((RefusalReason::NotFinite, FieldId::ClearM));
        }
        if !(self.clear_m >= 0.0 && self.clear_m < self.max_travel_m) {
            return Err((RefusalReason::OutOfRange, FieldId::ClearM));
        }
        if self.frame().is_none() {
            return Err((RefusalReason::OutOfRange, FieldId::DirectionFrame));
        }
        let k = self.k_e_max_n_per_m;
        if k != 0 && !(k >= K_E_MAX_RANGE[0] && k <= K_E_MAX_RANGE[1]) {
            return Err((RefusalReason::OutOfRange, FieldId::KeMax));
        }
        Ok(())
    }

    /// Validates the parameters of a probe: each field in its range, depth_m exactly 0 (a probe
    /// has no depth; a non-zero one means the client mixed up the tasks).
    pub const fn validate_probe(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(self.validate_common(limits));
        check!(within(self.depth_m, [0.0, 0.0], FieldId::DepthM));
        self.validate_axis()
    }

    /// Validates the parameters of an assembly: as [`TaskParamsV2::validate_probe`], but depth_m
    /// in its range.
    pub const fn validate_assemble(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(self.validate_common(limits));
        check!(within(self.depth_m, limits.depth_m, FieldId::DepthM));
        self.validate_axis()
    }

    /// Validates the parameters of `SetSetpoint`: f_imp_max (the new f_ref_imp) and f_ref in
    /// their ranges; the other fields are ignored.
    pub const fn validate_setpoint(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(within(self.f_imp_max, limits.f_imp_max, FieldId::FImpMax));
        check!(within(self.f_ref, limits.f_ref, FieldId::FRef));
        Ok(())
    }
}

impl MoveParamsV1 {
    /// Validates a move's content: the target kind, the fields that kind uses (finite, in the
    /// coarse ranges above; the quaternion unit), the velocity scale in (0, 1], the contact
    /// threshold 0 (default) or in [`CONTACT_FORCE_RANGE`], the interpolation code. The joint
    /// limits and the reachable workspace are the daemon's to check (`Unreachable`).
    pub const fn validate(&self) -> Result<MoveTarget, Refusal> {
        let target = match self.target() {
            Some(t) => t,
            None => return Err((RefusalReason::OutOfRange, FieldId::MoveTarget)),
        };
        match target {
            MoveTarget::Joints => check!(all_within(&self.q, JOINT_RANGE, FieldId::MoveJoints)),
            MoveTarget::Pose => {
                check!(all_within(&self.o_p, POSITION_RANGE, FieldId::MovePosition));
                check!(unit(&self.o_q, FieldId::MoveOrientation));
            }
            MoveTarget::Position => {
                check!(all_within(&self.o_p, POSITION_RANGE, FieldId::MovePosition))
            }
        }
        if !self.velocity_scale.is_finite() {
            return Err((RefusalReason::NotFinite, FieldId::VelocityScale));
        }
        if !(self.velocity_scale > 0.0 && self.velocity_scale <= 1.0) {
            return Err((RefusalReason::OutOfRange, FieldId::VelocityScale));
        }
        if !self.contact_force_n.is_finite() {
            return Err((RefusalReason::NotFinite, FieldId::ContactForceN));
        }
        if self.contact_force_n != 0.0 {
            check!(within(
                self.contact_force_n,
                CONTACT_FORCE_RANGE,
                FieldId::ContactForceN
            ));
        }
        if self.interpolation().is_none() {
            return Err((RefusalReason::OutOfRange, FieldId::Interpolation));
        }
        Ok(target)
    }
}

impl PayloadV1 {
    /// Validates a payload: mass in [`PAYLOAD_MASS_RANGE`], each COM coordinate in
    /// [`PAYLOAD_COM_RANGE`].
    pub const fn validate(&self) -> Result<(), Refusal> {
        check!(within(
            self.mass_kg,
            PAYLOAD_MASS_RANGE,
            FieldId::PayloadMass
        ));
        check!(all_within(
            &self.com_m,
            PAYLOAD_COM_RANGE,
            FieldId::PayloadCom
        ));
        Ok(())
    }
}

impl SetpointV1 {
    /// Validates the setpoint's content (not its lease token or seq, which are the daemon's to
    /// check): wire version; `valid_mask` non-empty with no unknown bit; each valid field finite
    /// and in range (f_ref_imp in `f_imp_max`, f_ref in `f_ref`). Fields
    /// whose bit is clear are not looked at.
    pub const fn validate(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        if self.check_version().is_err() {
            return Err((RefusalReason::VersionMismatch, FieldId::None));
        }
        if self.valid_mask == 0 || self.valid_mask & !Self::KNOWN_BITS != 0 {
            return Err((RefusalReason::OutOfRange, FieldId::ValidMask));
        }
        if let Some(v) = self.f_ref_imp() {
            check!(within(v, limits.f_imp_max, FieldId::FRefImp));
        }
        if let Some(v) = self.f_ref() {
            check!(within(v, limits.f_ref, FieldId::FRef));
        }
        Ok(())
    }
}

impl CommandV2 {
    /// Everything about a command that does not depend on the daemon's state: wire version
    /// (`VersionMismatch`), kind (`UnknownCommand`), and the parameters of `StartProbe`,
    /// `StartAssemble`, `SetSetpoint`, `Move` and `SetPayload`. Lease and robot-state checks are the daemon's.
    pub const fn validate(&self, limits: &TaskLimits) -> Result<CommandKind, Refusal> {
        let kind = match self.decode() {
            Ok(k) => k,
            Err(e) => return Err((e.refusal(), FieldId::None)),
        };
        let params = match kind {
            CommandKind::StartProbe => self.params.validate_probe(limits),
            CommandKind::StartAssemble => self.params.validate_assemble(limits),
            CommandKind::SetSetpoint => self.params.validate_setpoint(limits),
            CommandKind::Move => match self.motion.validate() {
                Ok(_) => Ok(()),
                Err(e) => Err(e),
            },
            CommandKind::SetPayload => self.payload.validate(),
            _ => Ok(()),
        };
        match params {
            Ok(()) => Ok(kind),
            Err(e) => Err(e),
        }
    }
}
