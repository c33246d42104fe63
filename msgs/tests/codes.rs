//! The code enums: stable numbers, stable names, round trips, and the documented numbering.

use osif_msgs::{
    CommandKind, DecodeError, DirectionFrame, FieldId, ModeCode, MoveInterpolation, MoveTarget,
    RefusalReason, RobotStateCode, TaskId,
};

macro_rules! round_trips {
    ($ty:ty) => {{
        for (i, v) in <$ty>::ALL.iter().enumerate() {
            assert_eq!(<$ty>::from_u32(v.as_u32()), Some(*v));
            assert_eq!(<$ty>::from_name(v.as_str()), Some(*v));
            assert_eq!(v.to_string(), v.as_str());
            assert!(!v.describe().is_empty());
            let name = v.as_str();
            assert!(
                name.bytes()
                    .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-'),
                "{name} is not kebab-case"
            );
            // names are unique
            for w in &<$ty>::ALL[i + 1..] {
                assert_ne!(v.as_str(), w.as_str());
                assert_ne!(v.as_u32(), w.as_u32());
            }
        }
    }};
}

#[test]
fn every_code_round_trips_through_u32_and_name() {
    round_trips!(RefusalReason);
    round_trips!(FieldId);
    round_trips!(RobotStateCode);
    round_trips!(TaskId);
    round_trips!(ModeCode);
    round_trips!(CommandKind);
    round_trips!(DirectionFrame);
    round_trips!(MoveTarget);
    round_trips!(MoveInterpolation);
}

#[test]
fn codes_have_the_documented_numbers() {
    use RefusalReason as R;
    let reasons = [
        (R::Accepted, 0, "accepted"),
        (R::NotFinite, 1, "not-finite"),
        (R::OutOfRange, 2, "out-of-range"),
        (R::NoLease, 3, "no-lease"),
        (R::LeaseHeldByOther, 4, "lease-held-by-other"),
        (R::BadLeaseToken, 5, "bad-lease-token"),
        (R::WrongState, 6, "wrong-state"),
        (R::Faulted, 7, "faulted"),
        (R::UnknownCommand, 8, "unknown-command"),
        (R::VersionMismatch, 9, "version-mismatch"),
        (R::StaleSequence, 10, "stale-sequence"),
        (R::Unreachable, 11, "unreachable"),
    ];
    assert_eq!(reasons.len(), R::ALL.len());
    for (r, code, name) in reasons {
        assert_eq!((r.as_u32(), r.as_str()), (code, name));
    }
    assert_eq!(FieldId::None.as_u32(), 0);
    assert_eq!(FieldId::FImpMax.as_u32(), 1);
    assert_eq!(FieldId::DepthM.as_u32(), 6);
    assert_eq!(RobotStateCode::Idle.as_u32(), 0);
    assert_eq!(RobotStateCode::Fault.as_u32(), 3);
    assert_eq!(TaskId::Assemble.as_u32(), 2);
    assert_eq!(ModeCode::Impact.as_u32(), 0);
    assert_eq!(ModeCode::Force.as_u32(), 1);
    assert_eq!(
        CommandKind::from_u32(0),
        None,
        "0 is deliberately not a command"
    );
    assert_eq!(CommandKind::AcquireLease.as_u32(), 1);
    assert_eq!(CommandKind::Status.as_u32(), 10);
    assert_eq!(CommandKind::Move.as_u32(), 11);
    assert_eq!(CommandKind::SetPayload.as_u32(), 12);
    assert_eq!(FieldId::Direction.as_u32(), 9);
    assert_eq!(FieldId::PayloadCom.as_u32(), 20);
    assert_eq!(FieldId::KeMax.as_u32(), 21);
    assert_eq!(RobotStateCode::Moving.as_u32(), 4);
    assert_eq!(TaskId::Move.as_u32(), 3);
    assert_eq!(DirectionFrame::Tool.as_u32(), 1);
    assert_eq!(MoveTarget::Position.as_u32(), 3);
    assert_eq!(MoveInterpolation::Cartesian.as_u32(), 2);
}

#[test]
fn unknown_codes_decode_to_none() {
    assert_eq!(RefusalReason::from_u32(12), None);
    assert_eq!(FieldId::from_u32(22), None);
    assert_eq!(RobotStateCode::from_u32(5), None);
    assert_eq!(TaskId::from_u32(4), None);
    assert_eq!(ModeCode::from_u32(2), None);
    assert_eq!(CommandKind::from_u32(13), None);
    assert_eq!(DirectionFrame::from_u32(2), None);
    assert_eq!(MoveTarget::from_u32(0), None);
    assert_eq!(MoveInterpolation::from_u32(3), None);
    assert_eq!(CommandKind::from_u32(u32::MAX), None);
    assert_eq!(RefusalReason::from_name("Accepted"), None);
}

#[test]
fn acquire_status_stop_and_hold_need_no_lease() {
    for k in CommandKind::ALL {
        let expected = !matches!(
            k,
            CommandKind::AcquireLease | CommandKind::Status | CommandKind::Stop | CommandKind::Hold
        );
        assert_eq!(k.needs_lease(), expected, "{k}");
    }
}

#[test]
fn decode_errors_name_themselves_and_map_to_refusals() {
    let e = DecodeError::UnknownCommandKind(42);
    assert!(e.to_string().starts_with("UnknownCommandKind"));
    assert!(e.to_string().contains("42"));
    assert_eq!(e.refusal(), RefusalReason::UnknownCommand);
    let v = DecodeError::VersionMismatch {
        expected: 1,
        found: 7,
    };
    assert!(v.to_string().starts_with("VersionMismatch"));
    assert_eq!(v.refusal(), RefusalReason::VersionMismatch);
}
