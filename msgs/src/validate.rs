//! Pure, allocation-free validation of the daemon-bound payloads.
//!
//! Fields are checked in declaration order; for each field first finiteness (`NotFinite`), then
//! the range (`OutOfRange`). The first failing field is reported, with its [`FieldId`]. Every
//! comparison is written so that a NaN limit refuses instead of accepting.

use crate::codes::{CommandKind, FieldId, RefusalReason};
use crate::payloads::{CommandV1, SetpointV1, TaskParamsV1};

/// A refusal: why, and which field (or [`FieldId::None`]). This is what [`ReplyV1::refuse`]
/// takes.
///
/// [`ReplyV1::refuse`]: crate::ReplyV1::refuse
pub type Refusal = (RefusalReason, FieldId);

/// The ranges task parameters and setpoints must lie in. The lower bounds that follow from the
/// meaning of a field (a time or travel is positive) are fixed; the others are here. The daemon
/// may tighten them from its config; [`TaskLimits::DEFAULT`] is the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskLimits {
    /// Upper bound of the impact force limit f_imp_max / f_ref_imp, N (range `(0, max]`).
    /// Default 30 N: the paper uses 10 or 20 N; 30 N leaves room without letting an approach hit
    /// hard enough to trip the contact-force abort.
    pub f_imp_max_max: f64,
    /// Lower bound of f_ref, N (inclusive). Default 6 N: the fuzzy switch hands over to force
    /// control at a contact force of about 5 N (α crosses α_min at 4.92 N with the default
    /// tuning); a reference below that would drop the robot back into impact mode and chatter.
    pub f_ref_min: f64,
    /// Upper bound of f_ref, N (inclusive). Default 60 N: twice the paper's 30 N, well inside what
    /// the Panda can press continuously.
    pub f_ref_max: f64,
    /// Upper bound of hold_s, s (range `[0, max]`). Default 60 s: a probe or insertion holds for
    /// seconds; a minute is generous.
    pub hold_s_max: f64,
    /// Upper bound of max_travel_m, m (range `(0, max]`). Default 0.5 m: more than any approach
    /// from the ready pose to the table needs, well inside the Panda's reach.
    pub max_travel_m_max: f64,
    /// Upper bound of timeout_s, s (range `(0, max]`). Default 300 s: five minutes bounds any task
    /// a client forgets about.
    pub timeout_s_max: f64,
    /// Upper bound of the assemble insertion depth depth_m, m (range `(0, max]`; a probe requires
    /// exactly 0). Default 0.2 m: longer than any shaft the gripper can carry a part onto.
    pub depth_m_max: f64,
}

impl TaskLimits {
    /// The reference limits (see each field).
    pub const DEFAULT: Self = Self {
        f_imp_max_max: 30.0,
        f_ref_min: 6.0,
        f_ref_max: 60.0,
        hold_s_max: 60.0,
        max_travel_m_max: 0.5,
        timeout_s_max: 300.0,
        depth_m_max: 0.2,
    };
}

impl Default for TaskLimits {
    /// [`TaskLimits::DEFAULT`].
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// `v` in `(0, max]`.
const fn positive_up_to(v: f64, max: f64, field: FieldId) -> Result<(), Refusal> {
    if !v.is_finite() {
        return Err((RefusalReason::NotFinite, field));
    }
    if v > 0.0 && v <= max {
        Ok(())
    } else {
        Err((RefusalReason::OutOfRange, field))
    }
}

/// `v` in `[min, max]`.
const fn within(v: f64, min: f64, max: f64, field: FieldId) -> Result<(), Refusal> {
    if !v.is_finite() {
        return Err((RefusalReason::NotFinite, field));
    }
    if v >= min && v <= max {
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

impl TaskParamsV1 {
    /// The fields both tasks share, in declaration order (f_imp_max .. timeout_s).
    const fn validate_common(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(positive_up_to(
            self.f_imp_max,
            limits.f_imp_max_max,
            FieldId::FImpMax
        ));
        check!(within(
            self.f_ref,
            limits.f_ref_min,
            limits.f_ref_max,
            FieldId::FRef
        ));
        check!(within(self.hold_s, 0.0, limits.hold_s_max, FieldId::HoldS));
        check!(positive_up_to(
            self.max_travel_m,
            limits.max_travel_m_max,
            FieldId::MaxTravelM
        ));
        check!(positive_up_to(
            self.timeout_s,
            limits.timeout_s_max,
            FieldId::TimeoutS
        ));
        Ok(())
    }

    /// Validates the parameters of a probe: f_imp_max in (0, max], f_ref in [min, max], hold_s
    /// in [0, max], max_travel_m in (0, max], timeout_s in (0, max], depth_m exactly 0 (a probe
    /// has no depth; a non-zero one means the client mixed up the tasks).
    pub const fn validate_probe(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(self.validate_common(limits));
        check!(within(self.depth_m, 0.0, 0.0, FieldId::DepthM));
        Ok(())
    }

    /// Validates the parameters of an assembly: as [`TaskParamsV1::validate_probe`], but depth_m
    /// in (0, max].
    pub const fn validate_assemble(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(self.validate_common(limits));
        check!(positive_up_to(
            self.depth_m,
            limits.depth_m_max,
            FieldId::DepthM
        ));
        Ok(())
    }

    /// Validates the parameters of `SetSetpoint`: f_imp_max (the new f_ref_imp) in (0, max] and
    /// f_ref in [min, max]; the other fields are ignored.
    pub const fn validate_setpoint(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(positive_up_to(
            self.f_imp_max,
            limits.f_imp_max_max,
            FieldId::FImpMax
        ));
        check!(within(
            self.f_ref,
            limits.f_ref_min,
            limits.f_ref_max,
            FieldId::FRef
        ));
        Ok(())
    }
}

impl SetpointV1 {
    /// Validates the setpoint's content (not its lease token or seq, which are the daemon's to
    /// check): wire version; `valid_mask` non-empty with no unknown bit; each valid field finite
    /// and in range (f_ref_imp in (0, f_imp_max_max], f_ref in [f_ref_min, f_ref_max]). Fields
    /// whose bit is clear are not looked at.
    pub const fn validate(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        if self.check_version().is_err() {
            return Err((RefusalReason::VersionMismatch, FieldId::None));
        }
        if self.valid_mask == 0 || self.valid_mask & !Self::KNOWN_BITS != 0 {
            return Err((RefusalReason::OutOfRange, FieldId::ValidMask));
        }
        if let Some(v) = self.f_ref_imp() {
            check!(positive_up_to(v, limits.f_imp_max_max, FieldId::FRefImp));
        }
        if let Some(v) = self.f_ref() {
            check!(within(v, limits.f_ref_min, limits.f_ref_max, FieldId::FRef));
        }
        Ok(())
    }
}

impl CommandV1 {
    /// Everything about a command that does not depend on the daemon's state: wire version
    /// (`VersionMismatch`), kind (`UnknownCommand`), and the parameters of `StartProbe`,
    /// `StartAssemble` and `SetSetpoint`. Lease and robot-state checks are the daemon's.
    pub const fn validate(&self, limits: &TaskLimits) -> Result<CommandKind, Refusal> {
        let kind = match self.decode() {
            Ok(k) => k,
            Err(e) => return Err((e.refusal(), FieldId::None)),
        };
        let params = match kind {
            CommandKind::StartProbe => self.params.validate_probe(limits),
            CommandKind::StartAssemble => self.params.validate_assemble(limits),
            CommandKind::SetSetpoint => self.params.validate_setpoint(limits),
            _ => Ok(()),
        };
        match params {
            Ok(()) => Ok(kind),
            Err(e) => Err(e),
        }
    }
}
