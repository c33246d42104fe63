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

    /// Validates the parameters of a probe: each field in its range, depth_m exactly 0 (a probe
    /// has no depth; a non-zero one means the client mixed up the tasks).
    pub const fn validate_probe(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(self.validate_common(limits));
        check!(within(self.depth_m, [0.0, 0.0], FieldId::DepthM));
        Ok(())
    }

    /// Validates the parameters of an assembly: as [`TaskParamsV1::validate_probe`], but depth_m
    /// in its range.
    pub const fn validate_assemble(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(self.validate_common(limits));
        check!(within(self.depth_m, limits.depth_m, FieldId::DepthM));
        Ok(())
    }

    /// Validates the parameters of `SetSetpoint`: f_imp_max (the new f_ref_imp) and f_ref in
    /// their ranges; the other fields are ignored.
    pub const fn validate_setpoint(&self, limits: &TaskLimits) -> Result<(), Refusal> {
        check!(within(self.f_imp_max, limits.f_imp_max, FieldId::FImpMax));
        check!(within(self.f_ref, limits.f_ref, FieldId::FRef));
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
