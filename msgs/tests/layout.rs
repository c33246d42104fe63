//! The wire layouts are stable: sizes, alignments and field offsets are pinned, every size is a
//! multiple of 8, and no struct has implicit padding (each field starts where the previous one
//! ends and the last one ends at the size).

use core::mem::{align_of, offset_of, size_of};

use iceoryx2::prelude::ZeroCopySend;
use osif_msgs::{CommandV1, ReplyV1, SetpointV1, StateV2, TaskParamsV1};

/// Asserts that the listed fields (all of them, in declaration order) tile the struct exactly.
macro_rules! assert_no_padding {
    ($ty:ty, $value:expr, [$($field:ident),+ $(,)?]) => {{
        let v: $ty = $value;
        let mut end = 0usize;
        $(
            let off = offset_of!($ty, $field);
            assert_eq!(
                off, end,
                "{}::{} starts at {} but the previous field ends at {} (padding)",
                stringify!($ty), stringify!($field), off, end
            );
            end = off + core::mem::size_of_val(&v.$field);
        )+
        assert_eq!(end, size_of::<$ty>(), "{} has trailing padding", stringify!($ty));
    }};
}

#[test]
fn sizes_and_alignments_are_pinned() {
    assert_eq!(size_of::<StateV2>(), 592);
    assert_eq!(size_of::<SetpointV1>(), 40);
    assert_eq!(size_of::<TaskParamsV1>(), 48);
    assert_eq!(size_of::<CommandV1>(), 80);
    assert_eq!(size_of::<ReplyV1>(), 56);
    for align in [
        align_of::<StateV2>(),
        align_of::<SetpointV1>(),
        align_of::<TaskParamsV1>(),
        align_of::<CommandV1>(),
        align_of::<ReplyV1>(),
    ] {
        assert_eq!(align, 8);
    }
}

#[test]
fn every_size_is_a_multiple_of_8() {
    for size in [
        size_of::<StateV2>(),
        size_of::<SetpointV1>(),
        size_of::<TaskParamsV1>(),
        size_of::<CommandV1>(),
        size_of::<ReplyV1>(),
    ] {
        assert_eq!(size % 8, 0, "size {size}");
    }
}

#[test]
fn state_has_no_padding() {
    assert_no_padding!(
        StateV2,
        StateV2::zeroed(),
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
    );
}

#[test]
fn setpoint_has_no_padding() {
    assert_no_padding!(
        SetpointV1,
        SetpointV1::zeroed(),
        [lease_token, seq, f_ref_imp, f_ref, valid_mask, wire_version]
    );
}

#[test]
fn task_params_have_no_padding() {
    assert_no_padding!(
        TaskParamsV1,
        TaskParamsV1::zeroed(),
        [f_imp_max, f_ref, hold_s, max_travel_m, timeout_s, depth_m]
    );
}

#[test]
fn command_has_no_padding() {
    assert_no_padding!(
        CommandV1,
        CommandV1::zeroed(),
        [
            client_id,
            lease_token,
            request_seq,
            params,
            kind,
            wire_version
        ]
    );
}

#[test]
fn reply_has_no_padding() {
    assert_no_padding!(
        ReplyV1,
        ReplyV1::zeroed(),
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
    );
}

#[test]
fn type_names_are_versioned() {
    // SAFETY: `type_name` is an `unsafe fn` only because implementing it wrongly is unsafe;
    // calling it has no precondition.
    unsafe {
        assert_eq!(<StateV2 as ZeroCopySend>::type_name(), "osif::StateV2");
        assert_eq!(
            <SetpointV1 as ZeroCopySend>::type_name(),
            "osif::SetpointV1"
        );
        assert_eq!(
            <TaskParamsV1 as ZeroCopySend>::type_name(),
            "osif::TaskParamsV1"
        );
        assert_eq!(<CommandV1 as ZeroCopySend>::type_name(), "osif::CommandV1");
        assert_eq!(<ReplyV1 as ZeroCopySend>::type_name(), "osif::ReplyV1");
    }
}

#[test]
fn constructors_give_well_formed_values() {
    let s = StateV2::default();
    assert_eq!(s.wire_version, osif_msgs::WIRE_VERSION);
    assert!(s.check_version().is_ok());
    assert_eq!(s.o_q_tcp, [0.0, 0.0, 0.0, 1.0]);
    assert!(s.z_c_latched.is_nan());
    assert_eq!(s.z_c_latched(), None);
    assert_eq!(s.ground_truth(), None);
    assert_eq!(s.lease_holder(), None);
    assert_eq!(s.robot_state(), Ok(osif_msgs::RobotStateCode::Idle));
    assert_eq!(s.task(), Ok(osif_msgs::TaskId::None));
    assert_eq!(s.mode(), Ok(osif_msgs::ModeCode::Impact));
    // zeroed is all-zero bytes, padding-free, so it compares equal to itself
    assert_eq!(StateV2::zeroed(), StateV2::zeroed());
    assert_eq!(CommandV1::default(), CommandV1::zeroed());
    assert!(CommandV1::zeroed().kind().is_err());
    assert_eq!(SetpointV1::default(), SetpointV1::zeroed());
    assert_eq!(ReplyV1::default(), ReplyV1::zeroed());
    assert_eq!(TaskParamsV1::default(), TaskParamsV1::zeroed());
}
