//! The documented rules for every daemon-bound payload, written independently of
//! `validate.rs`, and the checks a decoded payload must pass whoever produced it.
//!
//! Shared by `tests/hostile.rs` (proptest, 1e5 cases per property), `tests/fuzz_corpus.rs` (the
//! committed fuzz corpus, replayed on stable) and the cargo-fuzz targets in `fuzz/`
//! (coverage-guided, nightly), which include this file by path: one oracle, three drivers.
//! Each `check_*` panics with a message on the first broken rule.
#![allow(dead_code)]

use core::mem::size_of;

use osif_msgs::{
    CommandKind, CommandV2, DecodeError, FaultKind, FieldId, ModeCode, MoveParamsV1, PayloadV1,
    Refusal, RefusalReason, ReplyV1, RobotStateCode, SetpointV1, TaskId, TaskLimits,
    TaskOutcomeCode, TaskParamsV2, TaskPhaseCode, WIRE_VERSION, fault_description,
    robot_fault_name, robot_mode_name,
};

/// The limits every check uses: the daemon's defaults (a test in osif-daemon pins them to the
/// daemon's config).
pub const L: TaskLimits = TaskLimits::DEFAULT;

/// The values at and around the limits, and the float specials: where validators go wrong.
pub fn edge_f64s() -> Vec<f64> {
    [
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
    .collect()
}

/// A daemon-bound payload from the first `size_of::<T>()` bytes of `data`, zero-padded when
/// `data` is shorter (the fuzzers' and the corpus replay's view of "any bytes on the wire").
///
/// # Safety
/// Every bit pattern must be a valid `T`: true for `CommandV2`, `SetpointV1` and
/// `TaskParamsV2` (only integers and floats, no padding; `tests/layout.rs` checks the layout).
pub unsafe fn from_bytes<T: Copy>(data: &[u8]) -> T {
    let mut buf = vec![0u8; size_of::<T>()];
    let n = data.len().min(buf.len());
    buf[..n].copy_from_slice(&data[..n]);
    // SAFETY: `buf` holds exactly size_of::<T>() bytes; validity is the caller's promise;
    // unaligned read.
    unsafe { core::ptr::read_unaligned(buf.as_ptr().cast::<T>()) }
}

/// Bit-level view for "unchanged" checks (NaN != NaN, so compare bits).
pub fn bits<T: Copy>(v: &T) -> Vec<u8> {
    // SAFETY: T is one of the padding-free payloads; reading its bytes is fine.
    unsafe { core::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()).to_vec() }
}

// ---- the oracle: the documented rules ----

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

pub fn oracle_params(p: &TaskParamsV2, kind: CommandKind) -> Result<(), Refusal> {
    closed(p.f_imp_max, L.f_imp_max, FieldId::FImpMax)?;
    closed(p.f_ref, L.f_ref, FieldId::FRef)?;
    if kind == CommandKind::SetSetpoint {
        return Ok(());
    }
    closed(p.hold_s, L.hold_s, FieldId::HoldS)?;
    closed(p.max_travel_m, L.max_travel_m, FieldId::MaxTravelM)?;
    closed(p.timeout_s, L.timeout_s, FieldId::TimeoutS)?;
    if kind == CommandKind::StartAssemble {
        closed(p.depth_m, L.depth_m, FieldId::DepthM)?;
    } else {
        closed(p.depth_m, [0.0, 0.0], FieldId::DepthM)?;
    }
    // A unit vector within 1e-3, then a clearance that leaves travel, then a known frame.
    if p.direction.iter().any(|v| !v.is_finite()) {
        return Err((RefusalReason::NotFinite, FieldId::Direction));
    }
    let norm = p.direction.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(0.999..=1.001).contains(&norm) {
        return Err((RefusalReason::OutOfRange, FieldId::Direction));
    }
    if !p.clear_m.is_finite() {
        return Err((RefusalReason::NotFinite, FieldId::ClearM));
    }
    if p.clear_m < 0.0 || p.clear_m >= p.max_travel_m {
        return Err((RefusalReason::OutOfRange, FieldId::ClearM));
    }
    if p.direction_frame > 1 {
        return Err((RefusalReason::OutOfRange, FieldId::DirectionFrame));
    }
    // The stiffest expected surface: 0 (the daemon's) or 100 N/m .. 10 MN/m.
    if p.k_e_max_n_per_m != 0 && !(100..=10_000_000).contains(&p.k_e_max_n_per_m) {
        return Err((RefusalReason::OutOfRange, FieldId::KeMax));
    }
    Ok(())
}

fn each(v: &[f64], range: [f64; 2], f: FieldId) -> Result<(), Refusal> {
    v.iter().try_for_each(|&x| closed(x, range, f))
}

pub fn oracle_move(m: &MoveParamsV1) -> Result<(), Refusal> {
    match m.target {
        1 => each(&m.q, [-7.0, 7.0], FieldId::MoveJoints)?,
        2 => {
            each(&m.o_p, [-2.0, 2.0], FieldId::MovePosition)?;
            if m.o_q.iter().any(|v| !v.is_finite()) {
                return Err((RefusalReason::NotFinite, FieldId::MoveOrientation));
            }
            let norm = m.o_q.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(0.999..=1.001).contains(&norm) {
                return Err((RefusalReason::OutOfRange, FieldId::MoveOrientation));
            }
        }
        3 => each(&m.o_p, [-2.0, 2.0], FieldId::MovePosition)?,
        _ => return Err((RefusalReason::OutOfRange, FieldId::MoveTarget)),
    }
    if !m.velocity_scale.is_finite() {
        return Err((RefusalReason::NotFinite, FieldId::VelocityScale));
    }
    if !(m.velocity_scale > 0.0 && m.velocity_scale <= 1.0) {
        return Err((RefusalReason::OutOfRange, FieldId::VelocityScale));
    }
    if m.contact_force_n != 0.0 {
        closed(m.contact_force_n, [1.0, 100.0], FieldId::ContactForceN)?;
    }
    if m.interpolation > 2 {
        return Err((RefusalReason::OutOfRange, FieldId::Interpolation));
    }
    Ok(())
}

pub fn oracle_payload(p: &PayloadV1) -> Result<(), Refusal> {
    closed(p.mass_kg, [0.0, 3.0], FieldId::PayloadMass)?;
    each(&p.com_m, [-0.3, 0.3], FieldId::PayloadCom)
}

pub fn oracle_command(c: &CommandV2) -> Result<CommandKind, Refusal> {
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
        11 => CommandKind::Move,
        12 => CommandKind::SetPayload,
        _ => return Err((RefusalReason::UnknownCommand, FieldId::None)),
    };
    match kind {
        CommandKind::StartProbe | CommandKind::StartAssemble | CommandKind::SetSetpoint => {
            oracle_params(&c.params, kind).map(|()| kind)
        }
        CommandKind::Move => oracle_move(&c.motion).map(|()| kind),
        CommandKind::SetPayload => oracle_payload(&c.payload).map(|()| kind),
        _ => Ok(kind),
    }
}

pub fn oracle_setpoint(s: &SetpointV1) -> Result<(), Refusal> {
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

// ---- the checks ----

/// What every refusal must satisfy, whoever produced it.
pub fn assert_well_formed_refusal((reason, field): Refusal, request_seq: u64) {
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

/// `CommandV2::validate` (and the decoders it is built from) on one command: the oracle's
/// verdict, pure, a well-formed refusal, and an accepted task's parameters finite and in range.
pub fn check_command(c: &CommandV2) {
    let before = bits(c);
    let got = c.validate(&L);
    assert_eq!(bits(c), before, "validate changed the command");
    assert_eq!(c.validate(&L), got, "validate is not deterministic");
    assert_eq!(got, oracle_command(c), "validate disagrees with the rules");
    // The decoders agree with the validator's first steps.
    match c.decode() {
        Err(DecodeError::VersionMismatch { expected, found }) => {
            assert_eq!((expected, found), (WIRE_VERSION, c.wire_version));
            assert_eq!(got, Err((RefusalReason::VersionMismatch, FieldId::None)));
        }
        Err(e) => {
            assert_eq!(e, DecodeError::UnknownCommandKind(c.kind));
            assert!(c.kind().is_err());
            assert_eq!(got, Err((RefusalReason::UnknownCommand, FieldId::None)));
        }
        Ok(k) => {
            assert_eq!(c.kind(), Ok(k));
            assert_eq!(k.as_u32(), c.kind);
            assert_eq!(CommandKind::from_name(k.as_str()), Some(k));
            if let Ok(v) = got {
                assert_eq!(v, k);
            }
        }
    }
    match got {
        Err(r) => assert_well_formed_refusal(r, c.request_seq),
        Ok(k) => {
            // The oracle agreed; restate the safety-relevant part directly.
            if matches!(
                k,
                CommandKind::StartProbe | CommandKind::StartAssemble | CommandKind::SetSetpoint
            ) {
                assert!(c.params.f_imp_max.is_finite() && c.params.f_imp_max >= L.f_imp_max[0]);
                assert!(c.params.f_ref.is_finite() && c.params.f_ref >= L.f_ref[0]);
            }
        }
    }
}

/// The three parameter validators on their own, for every task kind.
pub fn check_params(p: &TaskParamsV2) {
    for (kind, got) in [
        (CommandKind::StartProbe, p.validate_probe(&L)),
        (CommandKind::StartAssemble, p.validate_assemble(&L)),
        (CommandKind::SetSetpoint, p.validate_setpoint(&L)),
    ] {
        assert_eq!(got, oracle_params(p, kind), "{kind:?}");
        if let Err(r) = got {
            assert_well_formed_refusal(r, 0);
        }
    }
}

/// `SetpointV1::validate` and its accessors on one setpoint.
pub fn check_setpoint(s: &SetpointV1) {
    let before = bits(s);
    let got = s.validate(&L);
    assert_eq!(bits(s), before, "validate changed the setpoint");
    assert_eq!(got, oracle_setpoint(s), "validate disagrees with the rules");
    assert_eq!(s.check_version().is_ok(), s.wire_version == WIRE_VERSION);
    assert_eq!(
        s.f_ref_imp().is_some(),
        s.valid_mask & SetpointV1::F_REF_IMP_VALID != 0
    );
    assert_eq!(
        s.f_ref().is_some(),
        s.valid_mask & SetpointV1::F_REF_VALID != 0
    );
    match got {
        Err(r) => assert_well_formed_refusal(r, s.seq),
        Ok(()) => {
            assert!(s.valid_mask != 0 && s.valid_mask & !SetpointV1::KNOWN_BITS == 0);
            for v in [s.f_ref_imp(), s.f_ref()].into_iter().flatten() {
                assert!(v.is_finite() && v > 0.0);
            }
        }
    }
}

/// Every code decoder: total (no panic), and a decoded code round-trips to its number.
pub fn check_codes(code: u32, byte: u8) {
    if let Some(v) = CommandKind::from_u32(code) {
        assert_eq!(v.as_u32(), code);
    }
    if let Some(v) = RefusalReason::from_u32(code) {
        assert_eq!(v.as_u32(), code);
    }
    if let Some(v) = FieldId::from_u32(code) {
        assert_eq!(v.as_u32(), code);
    }
    if let Some(v) = RobotStateCode::from_u32(code) {
        assert_eq!(v.as_u32(), code);
    }
    if let Some(v) = TaskId::from_u32(code) {
        assert_eq!(v.as_u32(), code);
    }
    if let Some(v) = ModeCode::from_u32(code) {
        assert_eq!(v.as_u32(), code);
    }
    if let Some(v) = TaskOutcomeCode::from_u32(code) {
        assert_eq!(v.as_u32(), code);
    }
    if let Some(v) = TaskPhaseCode::from_u32(code) {
        assert_eq!(v.as_u32(), code);
    }
    if let Some(v) = FaultKind::from_u32(code) {
        assert_eq!(v.as_u32(), code);
    }
    let _ = fault_description(code);
    let mut r = ReplyV1::zeroed();
    r.reason = code;
    r.field = code;
    r.robot_state = code;
    r.wire_version = code;
    assert_eq!(r.reason().is_ok(), RefusalReason::from_u32(code).is_some());
    assert_eq!(r.field().is_ok(), FieldId::from_u32(code).is_some());
    assert_eq!(
        r.robot_state().is_ok(),
        RobotStateCode::from_u32(code).is_some()
    );
    assert_eq!(r.check_version().is_ok(), code == WIRE_VERSION);
    let _ = (robot_mode_name(byte), robot_fault_name(byte));
}

// ---- payloads from a fuzzer's bytes ----

/// A cursor over a fuzzer's input, read past its end as zeros. Hand-written instead of the
/// `arbitrary` crate so the stable corpus replay needs no fuzzing dependency and decodes a
/// corpus file exactly as the fuzz target did.
pub struct Bytes<'a>(&'a [u8]);

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self(data)
    }

    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        let n = self.0.len().min(N);
        out[..n].copy_from_slice(&self.0[..n]);
        self.0 = &self.0[n..];
        out
    }

    pub fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }

    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }

    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }

    /// Any f64, with the edges over-represented (as `hostile.rs`'s strategy): a float
    /// comparison gives libFuzzer no feedback, so raw bits alone would almost never land a
    /// parameter inside its range.
    pub fn f64(&mut self) -> f64 {
        let unit = |x: u32| f64::from(x) / f64::from(u32::MAX);
        match self.u8() % 4 {
            0 => {
                let edges = edge_f64s();
                edges[usize::from(self.u8()) % edges.len()]
            }
            1 => f64::from_bits(self.u64()),
            2 => -1.0e3 + 2.0e3 * unit(self.u32()),
            _ => 100.0 * unit(self.u32()),
        }
    }

    /// A code: mostly in `0..=max + 1`, sometimes any u32.
    pub fn code(&mut self, max: u32) -> u32 {
        let b = self.u8();
        if b < 192 {
            u32::from(b) % (max + 2)
        } else {
            self.u32()
        }
    }

    /// The wire version, wrong one time in eight.
    pub fn wire_version(&mut self) -> u32 {
        if self.u8().is_multiple_of(8) {
            self.u32()
        } else {
            WIRE_VERSION
        }
    }

    pub fn params(&mut self) -> TaskParamsV2 {
        TaskParamsV2 {
            f_imp_max: self.f64(),
            f_ref: self.f64(),
            hold_s: self.f64(),
            max_travel_m: self.f64(),
            timeout_s: self.f64(),
            depth_m: self.f64(),
            direction: self.direction(),
            clear_m: if self.u8() < 192 { 0.0 } else { self.f64() },
            direction_frame: self.code(1),
            k_e_max_n_per_m: match self.u8() % 4 {
                0 | 1 => 0,
                2 => [99, 100, 50_000, 10_000_000, 10_000_001][usize::from(self.u8() % 5)],
                _ => self.u32(),
            },
        }
    }

    /// Mostly a unit vector (base -z or +x), sometimes three hostile numbers.
    fn direction(&mut self) -> [f64; 3] {
        match self.u8() % 4 {
            0 | 1 => TaskParamsV2::BASE_DOWN,
            2 => [1.0, 0.0, 0.0],
            _ => [self.f64(), self.f64(), self.f64()],
        }
    }

    pub fn motion(&mut self) -> MoveParamsV1 {
        let mut m = MoveParamsV1::zeroed();
        for v in &mut m.q {
            *v = self.f64() / 100.0;
        }
        for v in &mut m.o_p {
            *v = self.f64() / 500.0;
        }
        m.o_q = if self.u8() < 128 {
            [0.0, 0.0, 0.0, 1.0]
        } else {
            [self.f64(), self.f64(), self.f64(), self.f64()]
        };
        m.velocity_scale = if self.u8() < 128 { 0.5 } else { self.f64() };
        m.contact_force_n = if self.u8() < 128 { 0.0 } else { self.f64() };
        m.target = self.code(3);
        m.interpolation = self.code(2);
        m
    }

    pub fn payload(&mut self) -> PayloadV1 {
        PayloadV1 {
            mass_kg: self.f64() / 100.0,
            com_m: [
                self.f64() / 1000.0,
                self.f64() / 1000.0,
                self.f64() / 1000.0,
            ],
        }
    }

    fn rest(&self) -> &'a [u8] {
        self.0
    }
}

/// A command from a fuzzer's input: the raw bytes after an even first byte, else field by
/// field.
pub fn command_from(data: &[u8]) -> CommandV2 {
    let mut b = Bytes::new(data);
    if b.u8().is_multiple_of(2) {
        // SAFETY: CommandV2 holds only u64/u32/f64 fields and no padding.
        return unsafe { from_bytes(b.rest()) };
    }
    CommandV2 {
        client_id: b.u64(),
        lease_token: b.u64(),
        request_seq: b.u64(),
        params: b.params(),
        motion: b.motion(),
        payload: b.payload(),
        kind: b.code(12),
        wire_version: b.wire_version(),
    }
}

/// A setpoint from a fuzzer's input, as [`command_from`].
pub fn setpoint_from(data: &[u8]) -> SetpointV1 {
    let mut b = Bytes::new(data);
    if b.u8().is_multiple_of(2) {
        // SAFETY: SetpointV1 holds only u64/u32/f64 fields and no padding.
        return unsafe { from_bytes(b.rest()) };
    }
    SetpointV1 {
        lease_token: b.u64(),
        seq: b.u64(),
        f_ref_imp: b.f64(),
        f_ref: b.f64(),
        valid_mask: b.code(3),
        wire_version: b.wire_version(),
    }
}

/// Task parameters from a fuzzer's input, as [`command_from`].
pub fn params_from(data: &[u8]) -> TaskParamsV2 {
    let mut b = Bytes::new(data);
    if b.u8().is_multiple_of(2) {
        // SAFETY: TaskParamsV2 holds only f64 fields.
        return unsafe { from_bytes(b.rest()) };
    }
    b.params()
}

/// Fuzz target `command`: one input through [`check_command`].
pub fn fuzz_command(data: &[u8]) {
    check_command(&command_from(data));
}

/// Fuzz target `setpoint`: one input through [`check_setpoint`].
pub fn fuzz_setpoint(data: &[u8]) {
    check_setpoint(&setpoint_from(data));
}

/// Fuzz target `params`: one input through [`check_params`].
pub fn fuzz_params(data: &[u8]) {
    check_params(&params_from(data));
}

/// Fuzz target `codes`: a code and a byte through [`check_codes`].
pub fn fuzz_codes(data: &[u8]) {
    let mut b = Bytes::new(data);
    check_codes(b.u32(), b.u8());
}

/// One fuzz target's body: an input through its checks (panics on a broken rule).
pub type FuzzCheck = fn(&[u8]);

/// The fuzz targets by name (`fuzz/fuzz_targets/<name>.rs`, corpus `fuzz/corpus/<name>/`).
pub const FUZZ_TARGETS: [(&str, FuzzCheck); 4] = [
    ("command", fuzz_command),
    ("setpoint", fuzz_setpoint),
    ("params", fuzz_params),
    ("codes", fuzz_codes),
];
