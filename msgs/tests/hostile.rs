//! Hostile input: every daemon-bound payload built from arbitrary bytes (or
//! from adversarial field values) goes through every decoder and validator, 100 000 cases each.
//! Checked against an independent oracle of the documented rules (`oracle/mod.rs`, shared with
//! the fuzz corpus replay and the cargo-fuzz targets in `fuzz/`):
//!
//! * nothing panics, every bit pattern decodes to a value or a `DecodeError`;
//! * a payload is accepted exactly when the oracle says it is valid;
//! * every refusal carries a reason code that is not `Accepted` and decodes back from its wire
//!   number, names the field for `NotFinite` / `OutOfRange` (and the oracle's first bad field),
//!   and becomes a `ReplyV1` with `accepted == false`;
//! * validation is pure: the payload is bit-identical afterwards and a second call agrees.

mod oracle;
mod strategy;

use osif_msgs::{CommandV2, MoveParamsV1, PayloadV1, SetpointV1, TaskParamsV2, WIRE_VERSION};
use proptest::prelude::*;

/// Cases per property (required: at least 1e5).
const CASES: u32 = 100_000;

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
/// Every bit pattern must be a valid `T` (see [`oracle::from_bytes`]).
unsafe fn from_words<T: Copy, const N: usize>(words: [u64; N]) -> T {
    assert_eq!(core::mem::size_of::<[u64; N]>(), core::mem::size_of::<T>());
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_ne_bytes()).collect();
    // SAFETY: sizes checked above; validity is the caller's promise.
    unsafe { oracle::from_bytes(&bytes) }
}

/// Any f64, with the values at and around the limits over-represented.
fn hostile_f64() -> impl Strategy<Value = f64> {
    let edges = oracle::edge_f64s();
    prop_oneof![
        2 => prop::sample::select(edges),
        2 => any::<u64>().prop_map(f64::from_bits),
        1 => -1.0e3..1.0e3f64,
        1 => 0.0..100.0f64,
    ]
}

fn hostile_params() -> BoxedStrategy<TaskParamsV2> {
    strategy::hostile_params(|| hostile_f64().boxed())
}

/// `CommandV2`'s size in 8-byte words.
const COMMAND_WORDS: usize = core::mem::size_of::<CommandV2>() / 8;

/// A move: hostile numbers in every field, mostly-valid codes (so the fields behind them are
/// reached), mostly-unit quaternions.
fn hostile_motion() -> BoxedStrategy<MoveParamsV1> {
    (
        prop::array::uniform7(hostile_f64()),
        prop::array::uniform3(hostile_f64()),
        prop_oneof![2 => Just([0.0, 0.0, 0.0, 1.0]), 1 => prop::array::uniform4(hostile_f64())],
        prop_oneof![2 => Just(0.5), 1 => hostile_f64()],
        prop_oneof![2 => Just(0.0), 1 => hostile_f64()],
        hostile_u32_code(1..=3),
        hostile_u32_code(0..=2),
    )
        .prop_map(
            |(q, o_p, o_q, velocity_scale, contact_force_n, target, interpolation)| MoveParamsV1 {
                q,
                o_p,
                o_q,
                velocity_scale,
                contact_force_n,
                target,
                interpolation,
            },
        )
        .boxed()
}

fn hostile_payload() -> BoxedStrategy<PayloadV1> {
    (hostile_f64(), prop::array::uniform3(hostile_f64()))
        .prop_map(|(mass_kg, com_m)| PayloadV1 { mass_kg, com_m })
        .boxed()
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
fn hostile_command() -> impl Strategy<Value = CommandV2> {
    prop_oneof![
        1 => prop::collection::vec(any::<u64>(), COMMAND_WORDS)
            .prop_map(|w| {
                let bytes: Vec<u8> = w.iter().flat_map(|x| x.to_ne_bytes()).collect();
                // SAFETY: CommandV2 holds only u64/u32/f64 fields and no padding.
                unsafe { oracle::from_bytes::<CommandV2>(&bytes) }
            }),
        4 => (
            any::<u64>(),
            any::<u64>(),
            any::<u64>(),
            hostile_params(),
            (hostile_motion(), hostile_payload()),
            hostile_u32_code(0..=13),
            prop_oneof![4 => Just(WIRE_VERSION), 1 => any::<u32>()],
        )
            .prop_map(
                |(client_id, lease_token, request_seq, params, (motion, payload), kind, wire_version)| {
                    CommandV2 {
                        client_id,
                        lease_token,
                        request_seq,
                        params,
                        motion,
                        payload,
                        kind,
                        wire_version,
                    }
                },
            ),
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

proptest! {
    #![proptest_config(config())]

    /// `CommandV2::validate` (and the decoders it is built from) on hostile commands.
    #[test]
    fn hostile_commands_are_refused_with_a_reason(c in hostile_command()) {
        oracle::check_command(&c);
    }

    /// The three parameter validators on their own, for every task kind.
    #[test]
    fn hostile_task_params_are_refused_with_a_reason(p in hostile_params()) {
        oracle::check_params(&p);
    }

    /// `SetpointV1::validate` and its accessors on hostile setpoints.
    #[test]
    fn hostile_setpoints_are_refused_with_a_reason(s in hostile_setpoint()) {
        oracle::check_setpoint(&s);
    }

    /// Every code decoder: total (no panic), and a decoded code round-trips to its number.
    #[test]
    fn every_code_decoder_is_total(code in any::<u32>(), small in 0u32..64, byte in any::<u8>()) {
        oracle::check_codes(code, byte);
        oracle::check_codes(small, byte);
    }
}
