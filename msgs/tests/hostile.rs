//! Hostile input (issue 8, item 5): every daemon-bound payload built from arbitrary bytes (or
//! from adversarial field values) goes through every decoder and validator, 100 000 cases each.
//! Checked against an independent oracle written here from the documented rules:
//!
//! * nothing panics, every bit pattern decodes to a value or a `DecodeError`;
//! * a payload is accepted exactly when the oracle says it is valid;
//! * every refusal carries a reason code that is not `Accepted` and decodes back from its wire
//!   number, names the field for `NotFinite` / `OutOfRange` (and the oracle's first bad field),
//!   and becomes a `ReplyV1` with `accepted == false`;
//! * validation is pure: the payload is bit-identical afterwards and a second call agrees.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use core::mem::size_of;

use osif_msgs::{
    CommandKind, CommandV1, DecodeError, FaultKind, FieldId, ModeCode, Refusal, RefusalReason,
    ReplyV1, RobotStateCode, SetpointV1, TaskId, TaskLimits, TaskOutcomeCode, TaskParamsV1,
    TaskPhaseCode, WIRE_VERSION, fault_description, robot_fault_name, robot_mode_name,
};
use proptest::prelude::*;

/// Cases per property (the issue asks for >= 1e5).
const CASES: u32 = 100_000;
const L: TaskLimits = TaskLimits::DEFAULT;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: CASES,
        failure_persistence: None,
        ..ProptestConfig::with_cases(CASES)
    }
}

/// Reads a `T` from arbitrary words of exactly its size.
///
/// # Safety
/// Every bit pattern must be a valid `T`: true for the daemon-bound payloads (only integers and
/// floats, no padding; `tests/layout.rs` checks the layout).
unsafe fn from_words<T: Copy, const N: usize>(words: [u64; N]) -> T {
    assert_eq!(size_of::<[u64; N]>(), size_of::<T>());
    // SAFETY: sizes checked above; validity is the caller's promise; unaligned read.
    unsafe { core::ptr::read_unaligned(words.as_ptr().cast::<T>()) }
}

/// Bit-level view for "unchanged" checks (NaN != NaN, so compare bits).
fn bits<T: Copy>(v: &T) -> Vec<u8> {
    // SAFETY: T is one of the padding-free payloads; reading its bytes is fine.
    unsafe { core::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()).to_vec() }
}

/// Any f64, with the values at and around the limits over-represented.
fn hostile_f64() -> impl Strategy<Value = f64> {
    let edges: Vec<f64> = [
        0.0,
        L.f_imp_max[0],
        L.f_imp_max[1],
        L.f_ref[0],
        L.f_ref[1],
        L.hold_s[1],
        L.max_travel_m[0],
        L.max_travel_m[1],
        L.timeout_s[0],
        L.timeout_s[1],
        L.depth_m[0],
        L.depth_m[1],
    ]
    .iter()
    .flat_map(|&x| {
        [
            x,
            -x,
            f64::from_bits(x.to_bits().wrapping_add(1)),
            f64::from_bits(x.to_bits().wrapping_sub(1)),
        ]
    })
    .chain([
        f64::NAN,
        -f64::NAN,
        f64::from_bits(0x7FF0_0000_0000_0001), // signalling NaN
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::MIN_POSITIVE,
        f64::from_bits(1),
        f64::MAX,
        f64::MIN,
        -0.0,
    ])
    .collect();
    prop_oneof![
        2 => prop::sample::select(edges),
        2 => any::<u64>().prop_map(f64::from_bits),
        1 => -1.0e3..1.0e3f64,
        1 => 0.0..100.0f64,
    ]
}

fn hostile_params() -> impl Strategy<Value = TaskParamsV1> {
    prop::array::uniform6(hostile_f64()).prop_map(|p| TaskParamsV1 {
        f_imp_max: p[0],
        f_ref: p[1],
        hold_s: p[2],
        max_travel_m: p[3],
        timeout_s: p[4],
        depth_m: p[5],
    })
}

fn hostile_u32_code(valid: core::ops::RangeInclusive<u32>) -> impl Strategy<Value = u32> {
    prop_oneof![
        3 => valid,
        1 => Just(0u32),
        1 => Just(u32::MAX),
        1 => any::<u32>(),
    ]
}

/// A command: raw bytes, or adversarial field values.
fn hostile_command() -> impl Strategy<Value = CommandV1> {
    prop_oneof![
        1 => prop::array::uniform10(any::<u64>())
            // SAFETY: CommandV1 holds only u64/u32/f64 fields and no padding.
            .prop_map(|w| unsafe { from_words::<CommandV1, 10>(w) }),
        4 => (
            any::<u64>(),
            any::<u64>(),
            any::<u64>(),
            hostile_params(),
            hostile_u32_code(0..=11),
            prop_oneof![4 => Just(WIRE_VERSION), 1 => any::<u32>()],
        )
            .prop_map(|(client_id, lease_token, request_seq, params, kind, wire_version)| {
                CommandV1 {
                    client_id,
                    lease_token,
                    request_seq,
                    params,
                    kind,
                    wire_version,
                }
            }),
    ]
}

fn hostile_setpoint() -> impl Strategy<Value = SetpointV1> {
    prop_oneof![
        1 => prop::array::uniform5(any::<u64>())
            // SAFETY: SetpointV1 holds only u64/u32/f64 fields and no padding.
            .prop_map(|w| unsafe { from_words::<SetpointV1, 5>(w) }),
        4 => (
            any::<u64>(),
            any::<u64>(),
            hostile_f64(),
            hostile_f64(),
            prop_oneof![4 => 0u32..=4, 1 => any::<u32>()],
            prop_oneof![4 => Just(WIRE_VERSION), 1 => any::<u32>()],
        )
            .prop_map(|(lease_token, seq, f_ref_imp, f_ref, valid_mask, wire_version)| {
                SetpointV1 {
                    lease_token,
                    seq,
                    f_ref_imp,
                    f_ref,
                    valid_mask,
                    wire_version,
                }
            }),
    ]
}

// ---- the oracle: the documented rules, written independently of validate.rs ----

/// `[lo, hi]`
fn closed(v: f64, [lo, hi]: [f64; 2], f: FieldId) -> Result<(), Refusal> {
    if v.is_nan() || v.is_infinite() {
        Err((RefusalReason::NotFinite, f))
    } else if lo <= v && v <= hi {
        Ok(())
    } else {
        Err((RefusalReason::OutOfRange, f))
    }
}

fn oracle_params(p: &TaskParamsV1, kind: CommandKind) -> Result<(), Refusal> {
    closed(p.f_imp_max, L.f_imp_max, FieldId::FImpMax)?;
    closed(p.f_ref, L.f_ref, FieldId::FRef)?;
    if kind == CommandKind::SetSetpoint {
        return Ok(());
    }
    closed(p.hold_s, L.hold_s, FieldId::HoldS)?;
    closed(p.max_travel_m, L.max_travel_m, FieldId::MaxTravelM)?;
    closed(p.timeout_s, L.timeout_s, FieldId::TimeoutS)?;
    if kind == CommandKind::StartAssemble {
        closed(p.depth_m, L.depth_m, FieldId::DepthM)
    } else {
        closed(p.depth_m, [0.0, 0.0], FieldId::DepthM)
    }
}

fn oracle_command(c: &CommandV1) -> Result<CommandKind, Refusal> {
    if c.wire_version != WIRE_VERSION {
        return Err((RefusalReason::VersionMismatch, FieldId::None));
    }
    let kind = match c.kind {
        1 => CommandKind::AcquireLease,
        2 => CommandKind::RenewLease,
        3 => CommandKind::ReleaseLease,
        4 => CommandKind::StartProbe,
        5 => CommandKind::StartAssemble,
        6 => CommandKind::Stop,
        7 => CommandKind::Hold,
        8 => CommandKind::Recover,
        9 => CommandKind::SetSetpoint,
        10 => CommandKind::Status,
        _ => return Err((RefusalReason::UnknownCommand, FieldId::None)),
    };
    match kind {
        CommandKind::StartProbe | CommandKind::StartAssemble | CommandKind::SetSetpoint => {
            oracle_params(&c.params, kind).map(|()| kind)
        }
        _ => Ok(kind),
    }
}

fn oracle_setpoint(s: &SetpointV1) -> Result<(), Refusal> {
    if s.wire_version != WIRE_VERSION {
        return Err((RefusalReason::VersionMismatch, FieldId::None));
    }
    if s.valid_mask == 0 || s.valid_mask > 3 {
        return Err((RefusalReason::OutOfRange, FieldId::ValidMask));
    }
    if s.valid_mask & 1 != 0 {
        closed(s.f_ref_imp, L.f_imp_max, FieldId::FRefImp)?;
    }
    if s.valid_mask & 2 != 0 {
        closed(s.f_ref, L.f_ref, FieldId::FRef)?;
    }
    Ok(())
}

/// What every refusal must satisfy, whoever produced it.
fn assert_well_formed_refusal((reason, field): Refusal, request_seq: u64) {
    assert!(!reason.is_accepted(), "a refusal with reason Accepted");
    assert_eq!(RefusalReason::from_u32(reason.as_u32()), Some(reason));
    assert_eq!(FieldId::from_u32(field.as_u32()), Some(field));
    if matches!(reason, RefusalReason::NotFinite | RefusalReason::OutOfRange) {
        assert_ne!(field, FieldId::None, "{reason:?} without a field");
    } else {
        assert_eq!(field, FieldId::None, "{reason:?} names a field");
    }
    let r = ReplyV1::refuse(request_seq, reason, field, 1, RobotStateCode::Idle);
    assert!(!r.accepted);
    assert_eq!(r.reason().unwrap(), reason);
    assert_eq!(r.field().unwrap(), field);
    assert_eq!(r.request_seq, request_seq);
}

proptest! {
    #![proptest_config(config())]

    /// `CommandV1::validate` (and the decoders it is built from) on hostile commands.
    #[test]
    fn hostile_commands_are_refused_with_a_reason(c in hostile_command()) {
        let before = bits(&c);
        let got = c.validate(&L);
        prop_assert_eq!(bits(&c), before, "validate changed the command");
        prop_assert_eq!(c.validate(&L), got, "validate is not deterministic");
        prop_assert_eq!(got, oracle_command(&c));
        // The decoders agree with the validator's first steps.
        match c.decode() {
            Err(DecodeError::VersionMismatch { expected, found }) => {
                prop_assert_eq!((expected, found), (WIRE_VERSION, c.wire_version));
                prop_assert_eq!(got, Err((RefusalReason::VersionMismatch, FieldId::None)));
            }
            Err(e) => {
                prop_assert_eq!(e, DecodeError::UnknownCommandKind(c.kind));
                prop_assert!(c.kind().is_err());
                prop_assert_eq!(got, Err((RefusalReason::UnknownCommand, FieldId::None)));
            }
            Ok(k) => {
                prop_assert_eq!(c.kind(), Ok(k));
                prop_assert_eq!(k.as_u32(), c.kind);
                prop_assert_eq!(CommandKind::from_name(k.as_str()), Some(k));
                if let Ok(v) = got {
                    prop_assert_eq!(v, k);
                }
            }
        }
        match got {
            Err(r) => assert_well_formed_refusal(r, c.request_seq),
            Ok(k) => {
                // Accepted parameters are finite and in range (the oracle agreed; restate the
                // safety-relevant part directly).
                if matches!(k, CommandKind::StartProbe | CommandKind::StartAssemble | CommandKind::SetSetpoint) {
                    prop_assert!(c.params.f_imp_max.is_finite() && c.params.f_imp_max >= L.f_imp_max[0]);
                    prop_assert!(c.params.f_ref.is_finite() && c.params.f_ref >= L.f_ref[0]);
                }
            }
        }
    }

    /// The three parameter validators on their own, for every task kind.
    #[test]
    fn hostile_task_params_are_refused_with_a_reason(p in hostile_params()) {
        for (kind, got) in [
            (CommandKind::StartProbe, p.validate_probe(&L)),
            (CommandKind::StartAssemble, p.validate_assemble(&L)),
            (CommandKind::SetSetpoint, p.validate_setpoint(&L)),
        ] {
            prop_assert_eq!(got, oracle_params(&p, kind), "{:?}", kind);
            if let Err(r) = got {
                assert_well_formed_refusal(r, 0);
            }
        }
    }

    /// `SetpointV1::validate` and its accessors on hostile setpoints.
    #[test]
    fn hostile_setpoints_are_refused_with_a_reason(s in hostile_setpoint()) {
        let before = bits(&s);
        let got = s.validate(&L);
        prop_assert_eq!(bits(&s), before, "validate changed the setpoint");
        prop_assert_eq!(got, oracle_setpoint(&s));
        prop_assert_eq!(s.check_version().is_ok(), s.wire_version == WIRE_VERSION);
        prop_assert_eq!(s.f_ref_imp().is_some(), s.valid_mask & SetpointV1::F_REF_IMP_VALID != 0);
        prop_assert_eq!(s.f_ref().is_some(), s.valid_mask & SetpointV1::F_REF_VALID != 0);
        match got {
            Err(r) => assert_well_formed_refusal(r, s.seq),
            Ok(()) => {
                prop_assert!(s.valid_mask != 0 && s.valid_mask & !SetpointV1::KNOWN_BITS == 0);
                for v in [s.f_ref_imp(), s.f_ref()].into_iter().flatten() {
                    prop_assert!(v.is_finite() && v > 0.0);
                }
            }
        }
    }

    /// Every code decoder: total (no panic), and a decoded code round-trips to its number.
    #[test]
    fn every_code_decoder_is_total(code in any::<u32>(), small in 0u32..64, byte in any::<u8>()) {
        for c in [code, small] {
            if let Some(v) = CommandKind::from_u32(c) { prop_assert_eq!(v.as_u32(), c); }
            if let Some(v) = RefusalReason::from_u32(c) { prop_assert_eq!(v.as_u32(), c); }
            if let Some(v) = FieldId::from_u32(c) { prop_assert_eq!(v.as_u32(), c); }
            if let Some(v) = RobotStateCode::from_u32(c) { prop_assert_eq!(v.as_u32(), c); }
            if let Some(v) = TaskId::from_u32(c) { prop_assert_eq!(v.as_u32(), c); }
            if let Some(v) = ModeCode::from_u32(c) { prop_assert_eq!(v.as_u32(), c); }
            if let Some(v) = TaskOutcomeCode::from_u32(c) { prop_assert_eq!(v.as_u32(), c); }
            if let Some(v) = TaskPhaseCode::from_u32(c) { prop_assert_eq!(v.as_u32(), c); }
            if let Some(v) = FaultKind::from_u32(c) { prop_assert_eq!(v.as_u32(), c); }
            let _ = fault_description(c);
            let mut r = ReplyV1::zeroed();
            r.reason = c;
            r.field = c;
            r.robot_state = c;
            r.wire_version = c;
            prop_assert_eq!(r.reason().is_ok(), RefusalReason::from_u32(c).is_some());
            prop_assert_eq!(r.field().is_ok(), FieldId::from_u32(c).is_some());
            prop_assert_eq!(r.robot_state().is_ok(), RobotStateCode::from_u32(c).is_some());
            prop_assert_eq!(r.check_version().is_ok(), c == WIRE_VERSION);
        }
        let _ = (robot_mode_name(byte), robot_fault_name(byte));
    }
}
