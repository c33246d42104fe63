//! The layouts of the wire payloads, read from the Rust types themselves: every field's offset
//! comes from `core::mem::offset_of!`, its size and element type from the field's Rust type
//! (through [`WireType`]), the struct's size and alignment from `size_of`/`align_of`, and the
//! iceoryx2 type name from `ZeroCopySend::type_name`. Only the field *names* are listed here,
//! and [`Layout::check`] refuses a list that does not tile the struct exactly, so a field added
//! to (or removed from) a payload without updating the list stops the generator.

use core::mem::{align_of, offset_of, size_of};
use std::fmt;

use iceoryx2::prelude::ZeroCopySend;
use osif_msgs::{CommandV2, MoveParamsV1, PayloadV1, ReplyV1, SetpointV1, StateV3, TaskParamsV2};

/// A scalar wire type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    /// `u8`.
    U8,
    /// `u32`.
    U32,
    /// `u64`.
    U64,
    /// `f64`.
    F64,
    /// `bool` (one byte, 0 or 1; only in daemon-written payloads).
    Bool,
}

/// What a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// One scalar.
    Scalar(Scalar),
    /// A fixed-size array of scalars.
    Array(Scalar, usize),
    /// Another payload struct, by its Rust name.
    Struct(&'static str),
}

/// A Rust type that may appear in a wire payload, with its [`Kind`].
pub trait WireType {
    /// What the type is on the wire.
    const KIND: Kind;
}

impl WireType for u8 {
    const KIND: Kind = Kind::Scalar(Scalar::U8);
}
impl WireType for u32 {
    const KIND: Kind = Kind::Scalar(Scalar::U32);
}
impl WireType for u64 {
    const KIND: Kind = Kind::Scalar(Scalar::U64);
}
impl WireType for f64 {
    const KIND: Kind = Kind::Scalar(Scalar::F64);
}
impl WireType for bool {
    const KIND: Kind = Kind::Scalar(Scalar::Bool);
}
impl<const N: usize> WireType for [f64; N] {
    const KIND: Kind = Kind::Array(Scalar::F64, N);
}
impl<const N: usize> WireType for [u8; N] {
    const KIND: Kind = Kind::Array(Scalar::U8, N);
}
impl WireType for TaskParamsV2 {
    const KIND: Kind = Kind::Struct("TaskParamsV2");
}
impl WireType for MoveParamsV1 {
    const KIND: Kind = Kind::Struct("MoveParamsV1");
}
impl WireType for PayloadV1 {
    const KIND: Kind = Kind::Struct("PayloadV1");
}

/// One field of a payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// The Rust field name (also the Python and C name).
    pub name: &'static str,
    /// Byte offset (`offset_of!`).
    pub offset: usize,
    /// Byte size (`size_of` of the field's type).
    pub size: usize,
    /// What it holds.
    pub kind: Kind,
}

/// One payload struct.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// The Rust name (`StateV3`).
    pub name: &'static str,
    /// The iceoryx2 type name both sides compare on open (`osif::StateV3`).
    pub type_name: &'static str,
    /// `size_of`.
    pub size: usize,
    /// `align_of`.
    pub align: usize,
    /// Every field, in declaration (= offset) order.
    pub fields: Vec<Field>,
}

/// A field list that does not describe its struct exactly.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LayoutError {
    /// The struct.
    pub layout: &'static str,
    /// What is wrong.
    pub detail: String,
}

impl fmt::Display for LayoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: {}; update the field list of {} in wiregen/src/layout.rs to match msgs/src/payloads.rs",
            self.layout, self.detail, self.layout
        )
    }
}

impl std::error::Error for LayoutError {}

/// A [`Field`] of struct `S` whose type `T` is inferred from the accessor `_get`.
fn field<S, T: WireType, F: Fn(&S) -> &T>(name: &'static str, offset: usize, _get: F) -> Field {
    Field {
        name,
        offset,
        size: size_of::<T>(),
        kind: T::KIND,
    }
}

/// The [`Layout`] of payload `$ty` from the names of its fields, in declaration order.
macro_rules! layout {
    ($ty:ident, [$($f:ident),+ $(,)?]) => {
        Layout {
            name: stringify!($ty),
            type_name: type_name::<$ty>(),
            size: size_of::<$ty>(),
            align: align_of::<$ty>(),
            fields: vec![$(field(stringify!($f), offset_of!($ty, $f), |s: &$ty| &s.$f)),+],
        }
    };
}

/// The iceoryx2 type name of `T`.
fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is an `unsafe fn` only because *implementing* it wrongly is unsafe
    // (a name shared by two layouts); calling it has no precondition.
    unsafe { <T as ZeroCopySend>::type_name() }
}

impl Layout {
    /// Checks that the fields tile the struct: the first starts at 0, each starts where the
    /// previous one ends, the last ends at the size, and every size is a multiple of 8 (the
    /// layout rules of `msgs/src/payloads.rs`). A field missing from the list, or an implicit
    /// padding, fails here.
    pub fn check(&self) -> Result<(), LayoutError> {
        let fail = |detail: String| LayoutError {
            layout: self.name,
            detail,
        };
        let mut end = 0;
        for f in &self.fields {
            if f.offset != end {
                return Err(fail(format!(
                    "field `{}` starts at byte {} but the fields listed before it end at byte {end} (a field is missing from the list, or the struct has padding)",
                    f.name, f.offset
                )));
            }
            end = f.offset + f.size;
        }
        if end != self.size {
            return Err(fail(format!(
                "the listed fields cover {end} of its {} bytes (a field was added to the Rust type)",
                self.size
            )));
        }
        if !self.size.is_multiple_of(8) || self.align != 8 {
            return Err(fail(format!(
                "size {} / alignment {}: the wire rules want a multiple of 8 and alignment 8",
                self.size, self.align
            )));
        }
        Ok(())
    }
}

/// Every payload, nested types first (`TaskParamsV2` before `CommandV2`), each checked.
pub fn layouts() -> Result<Vec<Layout>, LayoutError> {
    let all = vec![
        layout!(
            StateV3,
            [
                seq,
                daemon_instance_id,
                time_s,
                q,
                dq,
                tau_cmd,
                o_p_tcp,
                o_q_tcp,
                o_v_tcp,
                o_omega_tcp,
                f_ext_hat_o,
                f_tare_o,
                f_hat,
                alpha,
                k_t,
                d_t,
                z_c_latched,
                f_ext_true_o,
                task_direction_o,
                contact_point_o,
                motion_progress,
                payload_mass_kg,
                payload_com_m,
                tare_payload_kg,
                lease_holder_id,
                cycles,
                missed_deadlines,
                sdre_fallbacks,
                last_setpoint_refused_seq,
                wire_version,
                robot_state,
                task_id,
                task_phase,
                task_outcome,
                fault_code,
                mode,
                longest_miss_run,
                last_wake_latency_ns,
                last_compute_ns,
                max_compute_ns,
                phase_switches,
                setpoints_received,
                setpoints_applied,
                setpoints_refused,
                last_setpoint_refusal,
                has_ground_truth,
                robot_mode,
                fci_version,
                command_success_pct,
                robot_fault,
                last_setpoint_refusal_field,
                reserved,
            ]
        ),
        layout!(
            SetpointV1,
            [lease_token, seq, f_ref_imp, f_ref, valid_mask, wire_version]
        ),
        layout!(
            TaskParamsV2,
            [
                f_imp_max,
                f_ref,
                hold_s,
                max_travel_m,
                timeout_s,
                depth_m,
                direction,
                clear_m,
                direction_frame,
                k_e_max_n_per_m
            ]
        ),
        layout!(
            MoveParamsV1,
            [
                q,
                o_p,
                o_q,
                velocity_scale,
                contact_force_n,
                target,
                interpolation
            ]
        ),
        layout!(PayloadV1, [mass_kg, com_m]),
        layout!(
            CommandV2,
            [
                client_id,
                lease_token,
                request_seq,
                params,
                motion,
                payload,
                kind,
                wire_version
            ]
        ),
        layout!(
            ReplyV1,
            [
                request_seq,
                lease_token,
                lease_expires_in_ms,
                daemon_instance_id,
                reason,
                field,
                robot_state,
                wire_version,
                accepted,
                reserved,
            ]
        ),
    ];
    for l in &all {
        l.check()?;
    }
    Ok(all)
}
