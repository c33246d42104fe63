//! State streams with a known shape, for tests of what consumes them.

use osif_msgs::{StateV3, TaskPhaseCode};

/// A synthetic 2 s probe as the daemon would publish it (1 kHz): free space, contact at 0.5 s
/// (the true force ramps at 200 N/s to 30 N), force mode from 0.52 s (α 0.9, K_t rising to
/// 2000 N/m over 1 s), hold from 0.8 s; the estimate reads 0.1 N above the truth. For the
/// recorder, metric and plot tests, which need a known trace.
pub fn synthetic_probe_states() -> Vec<StateV3> {
    (0..2000u64)
        .map(|i| {
            let t = i as f64 * 1e-3;
            let mut s = StateV3::new();
            s.seq = i;
            s.daemon_instance_id = 7;
            s.time_s = 10.0 + t;
            let f_true = if t < 0.5 {
                0.0
            } else {
                (200.0 * (t - 0.5)).min(30.0)
            };
            s.has_ground_truth = true;
            s.f_ext_true_o[2] = f_true;
            s.f_hat = f_true + 0.1;
            let force = t >= 0.52;
            s.mode = if force { 1 } else { 0 };
            s.alpha = if force { 0.9 } else { 0.0 };
            s.k_t = if force {
                2000.0 * (t - 0.52).min(1.0)
            } else {
                0.0
            };
            s.phase_switches = u32::from(force);
            s.task_phase = if t < 0.5 {
                TaskPhaseCode::Approach.as_u32()
            } else if t < 0.8 {
                TaskPhaseCode::Contact.as_u32()
            } else {
                TaskPhaseCode::Hold.as_u32()
            };
            s
        })
        .collect()
}
