//! The demo's figures of merit, computed from recorded rows (every time is daemon time).

use osif_msgs::{ModeCode, TaskPhaseCode};

use crate::csv::Row;

/// The contact force at which α crosses α_min with the default fuzzy tuning, N.
pub const SWITCHING_FORCE_N: f64 = 4.92;

/// What one task achieved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskMetrics {
    /// Largest contact force before the first switch to force mode, N (true force when the
    /// file has ground truth, else the estimate; the whole run if force mode never came).
    pub peak_impact_force_n: f64,
    /// Whether `peak_impact_force_n` is the ground truth.
    pub peak_is_true: bool,
    /// Mean |f − f_ref| over the last second of the hold phase, N (`None`: no hold phase).
    pub final_force_error_n: Option<f64>,
    /// Time of the first switch to force mode minus the time the true force first reached
    /// [`SWITCHING_FORCE_N`], s (`None` without ground truth or without either event).
    pub detection_delay_s: Option<f64>,
    /// Impact↔force switches (the last `phase_switches`).
    pub switches: u32,
}

/// Computes [`TaskMetrics`] for a task with reference force `f_ref`.
#[must_use]
pub fn task_metrics(rows: &[Row], f_ref: f64) -> TaskMetrics {
    let force_mode = ModeCode::Force.as_u32();
    let first_force = rows.iter().position(|r| r.mode == force_mode);
    let before = &rows[..first_force.unwrap_or(rows.len())];
    let has_truth = rows.iter().any(|r| r.f_true.is_some());
    let contact = |r: &Row| if has_truth { r.f_true } else { Some(r.f_hat) };
    let peak = before
        .iter()
        .filter_map(contact)
        .filter(|v| v.is_finite())
        .fold(0.0_f64, f64::max);

    let hold = TaskPhaseCode::Hold.as_u32();
    let final_force_error_n = rows
        .iter()
        .rev()
        .find(|r| r.task_phase == hold)
        .and_then(|last| {
            let from = last.time_s - 1.0;
            let errs: Vec<f64> = rows
                .iter()
                .filter(|r| r.task_phase == hold && r.time_s >= from && r.time_s <= last.time_s)
                .filter_map(|r| contact(r).map(|f| (f - f_ref).abs()))
                .filter(|e| e.is_finite())
                .collect();
            if errs.is_empty() {
                None
            } else {
                Some(errs.iter().sum::<f64>() / errs.len() as f64)
            }
        });

    let t_true_switch = rows
        .iter()
        .find(|r| r.f_true.is_some_and(|f| f >= SWITCHING_FORCE_N))
        .map(|r| r.time_s);
    let t_detect = first_force.map(|i| rows[i].time_s);
    let detection_delay_s = match (t_detect, t_true_switch) {
        (Some(d), Some(t)) => Some(d - t),
        _ => None,
    };
    TaskMetrics {
        peak_impact_force_n: peak,
        peak_is_true: has_truth,
        final_force_error_n,
        detection_delay_s,
        switches: rows.last().map_or(0, |r| r.phase_switches),
    }
}
