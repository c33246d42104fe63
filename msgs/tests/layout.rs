//! The wire layouts are stable: sizes, alignments and field offsets are pinned, every size is a
//! multiple of 8, and no struct has implicit padding (each field starts where the previous one
//! ends and the last one ends at the size).

use core::mem::{align_of, offset_of, size_of};

use iceoryx2::prelude::ZeroCopySend;
use osif_msgs::{CommandV2, MoveParamsV1, PayloadV1, ReplyV1, SetpointV1, StateV3, TaskParamsV2};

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
    assert_eq!(size_of::<StateV3>(), 688);
    assert_eq!(size_of::<SetpointV1>(), 40);
    assert_eq!(size_of::<TaskParamsV2>(), 88);
    assert_eq!(size_of::<MoveParamsV1>(), 136);
    assert_eq!(size_of::<PayloadV1>(), 32);
    assert_eq!(size_of::<CommandV2>(), 288);
    assert_eq!(size_of::<ReplyV1>(), 56);
    for align in [
        align_of::<StateV3>(),
        align_of::<SetpointV1>(),
        align_of::<TaskParamsV2>(),
        align_of::<MoveParamsV1>(),
        align_of::<PayloadV1>(),
        align_of::<CommandV2>(),
        align_of::<ReplyV1>(),
    ] {
        assert_eq!(align, 8);
    }
}

#[test]
fn every_size_is_a_multiple_of_8() {
    for size in [
        size_of::<StateV3>(),
        size_of::<SetpointV1>(),
        size_of::<TaskParamsV2>(),
        size_of::<MoveParamsV1>(),
        size_of::<PayloadV1>(),
        size_of::<CommandV2>(),
        size_of::<ReplyV1>(),
    ] {
        assert_eq!(size % 8, 0, "size {size}");
    }
}

#[test]
fn state_has_no_padding() {
    assert_no_padding!(
        StateV3,
        StateV3::zeroed(),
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
        TaskParamsV2,
        TaskParamsV2::zeroed(),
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
    );
}

#[test]
fn move_and_payload_have_no_padding() {
    assert_no_padding!(
        MoveParamsV1,
        MoveParamsV1::zeroed(),
        [
            q,
            o_p,
            o_q,
            velocity_scale,
            contact_force_n,
            target,
            interpolation
        ]
    );
    assert_no_padding!(PayloadV1, PayloadV1::zeroed(), [mass_kg, com_m]);
}

#[test]
fn command_has_no_padding() {
    assert_no_padding!(
        CommandV2,
        CommandV2::zeroed(),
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
        assert_eq!(<StateV3 as ZeroCopySend>::type_name(), "osif::StateV3");
        assert_eq!(
            <SetpointV1 as ZeroCopySend>::type_name(),
            "osif::SetpointV1"
        );
        assert_eq!(
            <TaskParamsV2 as ZeroCopySend>::type_name(),
            "osif::TaskParamsV2"
        );
        assert_eq!(<CommandV2 as ZeroCopySend>::type_name(), "osif::CommandV2");
        assert_eq!(<ReplyV1 as ZeroCopySend>::type_name(), "osif::ReplyV1");
    }
}

#[test]
fn constructors_give_well_formed_values() {
    let s = StateV3::default();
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
    assert_eq!(StateV3::zeroed(), StateV3::zeroed());
    assert_eq!(CommandV2::default(), CommandV2::zeroed());
    assert!(CommandV2::zeroed().kind().is_err());
    assert_eq!(SetpointV1::default(), SetpointV1::zeroed());
    assert_eq!(ReplyV1::default(), ReplyV1::zeroed());
    assert_eq!(TaskParamsV2::default(), TaskParamsV2::zeroed());
}
