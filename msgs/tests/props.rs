//! Property tests of the decoders and validators: they never panic on any input, they refuse a
//! NaN/inf/negative/too-large/too-small field with that field's id (the first failing field when
//! several fail), and they accept every valid parameter set.

use core::mem::{offset_of, size_of};

use osif_msgs::{
    CommandKind, CommandV2, FieldId, ModeCode, MoveParamsV1, PayloadV1, RefusalReason, ReplyV1,
    RobotStateCode, SetpointV1, StateV3, TaskId, TaskLimits, TaskParamsV2, WIRE_VERSION,
};
use proptest::prelude::*;

const CASES: u32 = 10_000;
const L: TaskLimits = TaskLimits::DEFAULT;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: CASES,
        ..ProptestConfig::default()
    }
}

/// Reads a `T` from exactly `size_of::<T>()` arbitrary bytes.
///
/// # Safety
/// Every bit pattern of the bytes must be a valid `T` (true for the daemon-bound payloads: only
/// `u64`/`u32`/`f64` fields and no padding, which `layout.rs` checks).
unsafe fn from_bytes<T: Copy>(bytes: &[u8]) -> T {
    assert_eq!(bytes.len(), size_of::<T>());
    // SAFETY: length checked; validity is the caller's promise; read_unaligned needs no alignment.
    unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) }
}

fn bytes_of<T>() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(any::<u8>(), size_of::<T>())
}

/// Any f64 bit pattern, with the special values over-represented.
fn any_f64_bits() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<u64>().prop_map(f64::from_bits),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-0.0),
        any::<f64>(),
    ]
}

/// A command from field values: every kind code near the valid ones or anywhere, the right or a
/// wrong version, any parameter bits.
fn any_command() -> impl Strategy<Value = CommandV2> {
    (
        any::<u64>(),
        any::<u64>(),
        any::<u64>(),
        prop::array::uniform6(any_f64_bits()),
        prop_oneof![0u32..=12, any::<u32>()],
        prop_oneof![3 => Just(WIRE_VERSION), 1 => any::<u32>()],
    )
        .prop_map(
            |(client_id, lease_token, request_seq, p, kind, wire_version)| CommandV2 {
                client_id,
                lease_token,
                request_seq,
                params: params_from(p),
                motion: MoveParamsV1::zeroed(),
                payload: PayloadV1::zeroed(),
                kind,
                wire_version,
            },
        )
}

fn params_from(p: [f64; 6]) -> TaskParamsV2 {
    TaskParamsV2 {
        f_imp_max: p[0],
        f_ref: p[1],
        hold_s: p[2],
        max_travel_m: p[3],
        timeout_s: p[4],
        depth_m: p[5],
        ..TaskParamsV2::base_down()
    }
}

/// The allowed range of one parameter.
#[derive(Debug, Clone, Copy)]
struct Spec {
    id: FieldId,
    lo: f64,
    lo_inclusive: bool,
    hi: f64,
}

const fn spec(id: FieldId, lo: f64, lo_inclusive: bool, hi: f64) -> Spec {
    Spec {
        id,
        lo,
        lo_inclusive,
        hi,
    }
}

/// The specs of the six parameters in field order, with the default limits.
fn specs(assemble: bool) -> [Spec; 6] {
    [
        spec(FieldId::FImpMax, L.f_imp_max[0], true, L.f_imp_max[1]),
        spec(FieldId::FRef, L.f_ref[0], true, L.f_ref[1]),
        spec(FieldId::HoldS, L.hold_s[0], true, L.hold_s[1]),
        spec(
            FieldId::MaxTravelM,
            L.max_travel_m[0],
            true,
            L.max_travel_m[1],
        ),
        spec(FieldId::TimeoutS, L.timeout_s[0], true, L.timeout_s[1]),
        if assemble {
            spec(FieldId::DepthM, L.depth_m[0], true, L.depth_m[1])
        } else {
            spec(FieldId::DepthM, 0.0, true, 0.0)
        },
    ]
}

/// The smallest f64 above a non-negative `x`.
fn above(x: f64) -> f64 {
    assert!(x >= 0.0);
    if x == 0.0 {
        f64::from_bits(1)
    } else {
        f64::from_bits(x.to_bits() + 1)
    }
}

/// The largest f64 below a positive `x`.
fn below(x: f64) -> f64 {
    assert!(x > 0.0);
    f64::from_bits(x.to_bits() - 1)
}

fn valid_value(s: Spec) -> BoxedStrategy<f64> {
    if s.lo == s.hi {
        return prop_oneof![Just(0.0), Just(-0.0)].boxed();
    }
    let lo = if s.lo_inclusive { s.lo } else { above(s.lo) };
    prop_oneof![Just(lo), Just(s.hi), lo..=s.hi].boxed()
}

/// An invalid value for `s` and the reason it must be refused with.
fn bad_value(s: Spec) -> BoxedStrategy<(f64, RefusalReason)> {
    let nf = RefusalReason::NotFinite;
    let oor = RefusalReason::OutOfRange;
    let mut options: Vec<BoxedStrategy<(f64, RefusalReason)>> = vec![
        Just((f64::NAN, nf)).boxed(),
        Just((f64::INFINITY, nf)).boxed(),
        Just((f64::NEG_INFINITY, nf)).boxed(),
        // any NaN bit pattern (quiet or signalling, either sign)
        (any::<bool>(), 1u64..(1u64 << 52))
            .prop_map(move |(neg, mantissa)| {
                let bits = (u64::from(neg) << 63) | (0x7ffu64 << 52) | mantissa;
                (f64::from_bits(bits), nf)
            })
            .boxed(),
        // negative
        (-1e300..=-1e-300f64).prop_map(move |v| (v, oor)).boxed(),
        // too large
        Just((above(s.hi), oor)).boxed(),
        (above(s.hi)..=f64::MAX).prop_map(move |v| (v, oor)).boxed(),
    ];
    if !s.lo_inclusive {
        options.push(Just((0.0, oor)).boxed());
        options.push(Just((-0.0, oor)).boxed());
    }
    if s.lo > 0.0 {
        // too small but positive (f_ref below the contact-switching force)
        options.push((0.0..=below(s.lo)).prop_map(move |v| (v, oor)).boxed());
    }
    prop::strategy::Union::new(options).boxed()
}

fn valid_params(assemble: bool) -> impl Strategy<Value = [f64; 6]> {
    let s = specs(assemble);
    [
        valid_value(s[0]),
        valid_value(s[1]),
        valid_value(s[2]),
        valid_value(s[3]),
        valid_value(s[4]),
        valid_value(s[5]),
    ]
}

fn validate(assemble: bool, p: &TaskParamsV2) -> Result<(), (RefusalReason, FieldId)> {
    if assemble {
        p.validate_assemble(&L)
    } else {
        p.validate_probe(&L)
    }
}

/// (assemble?, valid params, one bad field index, its bad value and the expected reason)
fn one_bad_field() -> impl Strategy<Value = (bool, [f64; 6], usize, f64, RefusalReason)> {
    (any::<bool>(), 0usize..6).prop_flat_map(|(assemble, i)| {
        (
            Just(assemble),
            valid_params(assemble),
            Just(i),
            bad_value(specs(assemble)[i]),
        )
            .prop_map(|(a, p, i, (v, r))| (a, p, i, v, r))
    })
}

/// (assemble?, params with the fields in a non-empty mask replaced by bad values, first bad index,
/// its expected reason)
fn several_bad_fields() -> impl Strategy<Value = (bool, [f64; 6], usize, RefusalReason)> {
    (any::<bool>(), 1u8..64).prop_flat_map(|(assemble, mask)| {
        let s = specs(assemble);
        let bad: [BoxedStrategy<(f64, RefusalReason)>; 6] = [
            bad_value(s[0]),
            bad_value(s[1]),
            bad_value(s[2]),
            bad_value(s[3]),
            bad_value(s[4]),
            bad_value(s[5]),
        ];
        (Just(assemble), Just(mask), valid_params(assemble), bad).prop_map(
            |(assemble, mask, mut p, bad)| {
                let first = mask.trailing_zeros() as usize;
                for (i, (v, _)) in bad.iter().enumerate() {
                    if mask & (1 << i) != 0 {
                        p[i] = *v;
                    }
                }
                (assemble, p, first, bad[first].1)
            },
        )
    })
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn command_decoders_never_panic_on_arbitrary_bytes(bytes in bytes_of::<CommandV2>()) {
        // SAFETY: CommandV2 holds only u64/u32/f64 and no padding.
        let c: CommandV2 = unsafe { from_bytes(&bytes) };
        let kind = c.kind();
        let decoded = c.decode();
        let validated = c.validate(&L);
        let _ = c.params.validate_probe(&L);
        let _ = c.params.validate_assemble(&L);
        let _ = c.params.validate_setpoint(&L);
        if let Ok(k) = validated {
            prop_assert_eq!(kind, Ok(k));
            prop_assert_eq!(decoded, Ok(k));
            prop_assert_eq!(c.wire_version, WIRE_VERSION);
        }
    }

    #[test]
    fn setpoint_validation_never_panics_on_arbitrary_bytes(bytes in bytes_of::<SetpointV1>()) {
        // SAFETY: SetpointV1 holds only u64/u32/f64 and no padding.
        let s: SetpointV1 = unsafe { from_bytes(&bytes) };
        if s.validate(&L).is_ok() {
            prop_assert_eq!(s.wire_version, WIRE_VERSION);
            prop_assert!(s.valid_mask != 0 && s.valid_mask & !SetpointV1::KNOWN_BITS == 0);
            prop_assert!(s.f_ref_imp().is_none_or(|v| (L.f_imp_max[0]..=L.f_imp_max[1]).contains(&v)));
            prop_assert!(s.f_ref().is_none_or(|v| (L.f_ref[0]..=L.f_ref[1]).contains(&v)));
        }
    }

    #[test]
    fn state_and_reply_decoders_never_panic_on_arbitrary_bytes(
        state_bytes in bytes_of::<StateV3>(),
        reply_bytes in bytes_of::<ReplyV1>(),
    ) {
        let mut state_bytes = state_bytes;
        let mut reply_bytes = reply_bytes;
        // the bools are the only fields with invalid bit patterns; the daemon writes them
        state_bytes[offset_of!(StateV3, has_ground_truth)] &= 1;
        reply_bytes[offset_of!(ReplyV1, accepted)] &= 1;
        // SAFETY: after masking the bool bytes every field holds a valid bit pattern.
        let s: StateV3 = unsafe { from_bytes(&state_bytes) };
        // SAFETY: as above.
        let r: ReplyV1 = unsafe { from_bytes(&reply_bytes) };
        prop_assert_eq!(s.robot_state().ok(), RobotStateCode::from_u32(s.robot_state));
        prop_assert_eq!(s.task().ok(), TaskId::from_u32(s.task_id));
        prop_assert_eq!(s.mode().ok(), ModeCode::from_u32(s.mode));
        prop_assert_eq!(s.z_c_latched().is_some(), s.z_c_latched.is_finite());
        let _ = (s.ground_truth(), s.lease_holder(), s.check_version());
        prop_assert_eq!(r.reason().ok(), RefusalReason::from_u32(r.reason));
        prop_assert_eq!(r.field().ok(), FieldId::from_u32(r.field));
        prop_assert_eq!(r.robot_state().ok(), RobotStateCode::from_u32(r.robot_state));
        let _ = r.check_version();
    }

    #[test]
    fn command_validation_never_panics_on_arbitrary_values(c in any_command()) {
        match c.validate(&L) {
            Ok(k) => {
                prop_assert_eq!(c.kind(), Ok(k));
                let params_ok = match k {
                    CommandKind::StartProbe => c.params.validate_probe(&L),
                    CommandKind::StartAssemble => c.params.validate_assemble(&L),
                    CommandKind::SetSetpoint => c.params.validate_setpoint(&L),
                    _ => Ok(()),
                };
                prop_assert_eq!(params_ok, Ok(()));
            }
            Err((RefusalReason::VersionMismatch, FieldId::None)) => {
                prop_assert_ne!(c.wire_version, WIRE_VERSION);
            }
            Err((RefusalReason::UnknownCommand, FieldId::None)) => {
                prop_assert_eq!(c.wire_version, WIRE_VERSION);
                prop_assert!(CommandKind::from_u32(c.kind).is_none());
            }
            Err((reason, field)) => {
                prop_assert!(matches!(reason, RefusalReason::NotFinite | RefusalReason::OutOfRange));
                prop_assert_ne!(field, FieldId::None);
            }
        }
    }

    #[test]
    fn every_code_decodes_or_is_refused(code in prop_oneof![0u32..=16, any::<u32>()]) {
        macro_rules! check {
            ($ty:ty) => {
                match <$ty>::from_u32(code) {
                    Some(v) => {
                        prop_assert_eq!(v.as_u32(), code);
                        prop_assert_eq!(<$ty>::from_name(v.as_str()), Some(v));
                    }
                    None => prop_assert!(<$ty>::ALL.iter().all(|v| v.as_u32() != code)),
                }
            };
        }
        check!(RefusalReason);
        check!(FieldId);
        check!(RobotStateCode);
        check!(TaskId);
        check!(ModeCode);
        check!(CommandKind);
    }

    #[test]
    fn valid_params_are_accepted(assemble in any::<bool>(), p in valid_params(false), d in L.depth_m[0]..=L.depth_m[1]) {
        let mut p = p;
        if assemble {
            p[5] = d;
        }
        let params = params_from(p);
        prop_assert_eq!(validate(assemble, &params), Ok(()));
        prop_assert_eq!(params.validate_setpoint(&L), Ok(()));
        let kind = if assemble { CommandKind::StartAssemble } else { CommandKind::StartProbe };
        let cmd = CommandV2::new(kind, 7, 9, 11).with_params(params);
        prop_assert_eq!(cmd.validate(&L), Ok(kind));
    }

    #[test]
    fn a_bad_field_is_refused_with_its_id((assemble, p, i, bad, reason) in one_bad_field()) {
        let mut p = p;
        p[i] = bad;
        let params = params_from(p);
        let expected = Err((reason, specs(assemble)[i].id));
        prop_assert_eq!(validate(assemble, &params), expected);
        let kind = if assemble { CommandKind::StartAssemble } else { CommandKind::StartProbe };
        let cmd = CommandV2::new(kind, 1, 2, 3).with_params(params);
        prop_assert_eq!(cmd.validate(&L).map(|_| ()), expected);
    }

    #[test]
    fn the_first_failing_field_is_reported((assemble, p, first, reason) in several_bad_fields()) {
        let params = params_from(p);
        prop_assert_eq!(validate(assemble, &params), Err((reason, specs(assemble)[first].id)));
    }

    #[test]
    fn setpoint_validation_accepts_valid_and_names_the_bad_field(
        imp in prop_oneof![valid_value(specs(true)[0]).prop_map(|v| (v, None)),
                           bad_value(specs(true)[0]).prop_map(|(v, r)| (v, Some(r)))],
        fref in prop_oneof![valid_value(specs(true)[1]).prop_map(|v| (v, None)),
                            bad_value(specs(true)[1]).prop_map(|(v, r)| (v, Some(r)))],
        use_imp in any::<bool>(),
        use_fref in any::<bool>(),
        extra_bits in prop_oneof![3 => Just(0u32), 1 => any::<u32>()],
    ) {
        let mut s = SetpointV1::new(
            5,
            6,
            use_imp.then_some(imp.0),
            use_fref.then_some(fref.0),
        );
        s.valid_mask |= extra_bits;
        let expected = if s.valid_mask == 0 || s.valid_mask & !SetpointV1::KNOWN_BITS != 0 {
            Err((RefusalReason::OutOfRange, FieldId::ValidMask))
        } else if let (true, Some(r)) = (use_imp, imp.1) {
            Err((r, FieldId::FRefImp))
        } else if let (true, Some(r)) = (use_fref, fref.1) {
            Err((r, FieldId::FRef))
        } else {
            Ok(())
        };
        prop_assert_eq!(s.validate(&L), expected);
        // a setpoint of another version is refused before anything else
        let mut other = s;
        other.wire_version = WIRE_VERSION + 1;
        prop_assert_eq!(other.validate(&L), Err((RefusalReason::VersionMismatch, FieldId::None)));
    }

    #[test]
    fn reply_accepted_flag_matches_its_reason(
        seq in any::<u64>(),
        reason in prop::sample::select(RefusalReason::ALL),
        field in prop::sample::select(FieldId::ALL),
        state in prop::sample::select(RobotStateCode::ALL),
    ) {
        let r = ReplyV1::refuse(seq, reason, field, 99, state);
        prop_assert_eq!(r.accepted, reason == RefusalReason::Accepted);
        prop_assert_eq!(r.reason(), Ok(reason));
        prop_assert_eq!(r.field(), Ok(field));
        prop_assert_eq!(r.robot_state(), Ok(state));
        prop_assert_eq!(r.request_seq, seq);
        prop_assert!(r.check_version().is_ok());
    }
}

#[test]
fn limits_that_are_nan_refuse_everything() {
    let nan = TaskLimits {
        f_imp_max: [1.0, f64::NAN],
        ..TaskLimits::DEFAULT
    };
    let p = TaskParamsV2 {
        f_imp_max: 10.0,
        f_ref: 30.0,
        hold_s: 2.0,
        max_travel_m: 0.2,
        timeout_s: 30.0,
        depth_m: 0.0,
        ..TaskParamsV2::base_down()
    };
    assert_eq!(p.validate_probe(&TaskLimits::DEFAULT), Ok(()));
    assert_eq!(
        p.validate_probe(&nan),
        Err((RefusalReason::OutOfRange, FieldId::FImpMax))
    );
}

#[test]
fn a_probe_with_a_depth_and_an_assembly_without_one_are_refused() {
    let mut p = TaskParamsV2 {
        f_imp_max: 20.0,
        f_ref: 30.0,
        hold_s: 0.0,
        max_travel_m: 0.3,
        timeout_s: 60.0,
        depth_m: 0.01,
        ..TaskParamsV2::base_down()
    };
    assert_eq!(
        p.validate_probe(&L),
        Err((RefusalReason::OutOfRange, FieldId::DepthM))
    );
    assert_eq!(p.validate_assemble(&L), Ok(()));
    p.depth_m = 0.0;
    assert_eq!(p.validate_probe(&L), Ok(()));
    assert_eq!(
        p.validate_assemble(&L),
        Err((RefusalReason::OutOfRange, FieldId::DepthM))
    );
}

#[test]
fn f_ref_below_the_switching_force_is_refused() {
    let p = TaskParamsV2 {
        f_imp_max: 10.0,
        f_ref: 5.0,
        hold_s: 1.0,
        max_travel_m: 0.1,
        timeout_s: 10.0,
        depth_m: 0.0,
        ..TaskParamsV2::base_down()
    };
    assert_eq!(
        p.validate_probe(&L),
        Err((RefusalReason::OutOfRange, FieldId::FRef))
    );
    assert_eq!(TaskParamsV2 { f_ref: 6.0, ..p }.validate_probe(&L), Ok(()));
}

#[test]
fn commands_of_another_version_or_kind_are_refused_first() {
    let mut c = CommandV2::new(CommandKind::StartProbe, 1, 2, 3); // zero params: invalid
    assert_eq!(
        c.validate(&L),
        Err((RefusalReason::OutOfRange, FieldId::FImpMax))
    );
    c.wire_version = 0;
    assert_eq!(
        c.validate(&L),
        Err((RefusalReason::VersionMismatch, FieldId::None))
    );
    c.wire_version = WIRE_VERSION;
    c.kind = 0;
    assert_eq!(
        c.validate(&L),
        Err((RefusalReason::UnknownCommand, FieldId::None))
    );
    // kinds without parameters ignore them, even NaN ones
    let mut status = CommandV2::new(CommandKind::Status, 1, 0, 4);
    status.params.f_ref = f64::NAN;
    assert_eq!(status.validate(&L), Ok(CommandKind::Status));
}
