//! The figures of merit of one run (`metrics.json`, lab/EXPERIMENTS.md). SI units; true values
//! from the simulator's ground truth. Times are simulated seconds since the simulator started
//! (the task starts at the first cycle).
//!
//! The contact metrics (`impact_peak_n`, `impact_ratio`, `max_force_n`, `estimate_lag_s`,
//! `contact_to_force_mode_s`, `false_switches`, `time_to_contact_s`, `standoff_m`) are the
//! client's [`osif_client::metrics::task_metrics`] on the run's state rows, so the experiments,
//! the `osif probe` / `demo` summaries and the report measure the same thing; their definitions
//! are there. The force-regulation metrics are the lab's own:
//! * `approach_speed_mps`: the true TCP speed along -z at the first contact.
//! * `steady_state_force_error_n`: mean |f − f_ref| over the last second of the hold phase.
//! * `force_overshoot_pct`: (max f over contact and hold after the switch − f_ref) / f_ref,
//!   in %, at least 0.
//! * `settling_time_s`: from the switch to force mode (the reaction) until f stays within
//!   ±2 % of f_ref through the end of the hold.
//! * `wrench_rmse_n`: RMS of |f̂ − f| (force vectors, base frame) over the cycles in contact.
//! * `contact_time_s`: true force first > 0.1 N; `reaction_time_s`: first cycle in force mode.

use osif_msgs::{ModeCode, TaskPhaseCode};
use serde::{Deserialize, Serialize};

use crate::{Run, Sample};
use osif_client::metrics::{CONTACT_N, task_metrics};
use osif_control::task::TaskOutcome;

/// `metrics.json`: exactly the 20 keys documented in lab/EXPERIMENTS.md.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub task_completed: bool,
    /// Guard, robot and controller fault events.
    pub faults: u32,
    pub f_ref_imp_n: f64,
    pub f_ref_n: f64,
    pub impact_peak_n: Option<f64>,
    pub impact_ratio: Option<f64>,
    pub max_force_n: Option<f64>,
    pub approach_speed_mps: Option<f64>,
    pub steady_state_force_error_n: Option<f64>,
    pub force_overshoot_pct: Option<f64>,
    pub settling_time_s: Option<f64>,
    pub wrench_rmse_n: Option<f64>,
    pub phase_switches: u32,
    pub false_switches: u32,
    pub estimate_lag_s: Option<f64>,
    pub contact_to_force_mode_s: Option<f64>,
    pub time_to_contact_s: Option<f64>,
    pub standoff_m: Option<f64>,
    pub contact_time_s: Option<f64>,
    pub reaction_time_s: Option<f64>,
}

/// Index of the first sample in contact (true force above the contact threshold).
fn first_contact(s: &[Sample]) -> Option<usize> {
    s.iter().position(|x| x.f_true() > CONTACT_N)
}

/// Index of the first sample in force mode.
fn first_force_mode(s: &[Sample]) -> Option<usize> {
    let force = ModeCode::Force.as_u32();
    s.iter().position(|x| x.mode == force)
}

/// Mean true force over the hold phase, N.
#[must_use]
pub fn hold_force_mean(s: &[Sample]) -> Option<f64> {
    let hold = TaskPhaseCode::Hold.as_u32();
    let v: Vec<f64> = s
        .iter()
        .filter(|x| x.task_phase == hold)
        .map(Sample::f_true)
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Computes the metrics of a run.
#[must_use]
pub fn compute(run: &Run) -> Metrics {
    let s = &run.samples;
    let f_ref = run.inputs.f_ref_n;
    let hold = TaskPhaseCode::Hold.as_u32();
    let contact_phase = TaskPhaseCode::Contact.as_u32();
    let ic = first_contact(s);
    let is = first_force_mode(s);
    let contact = task_metrics(&run.rows, run.inputs.f_imp_n, f_ref);
    let approach = ic.map(|i| (-s[i].vz_true).max(0.0));
    let last_hold = s.iter().rposition(|x| x.task_phase == hold);
    let steady = last_hold.and_then(|l| {
        let from = s[l].t - 1.0;
        let e: Vec<f64> = s[..=l]
            .iter()
            .filter(|x| x.task_phase == hold && x.t >= from - 1e-9)
            .map(|x| (x.f_true() - f_ref).abs())
            .collect();
        (!e.is_empty()).then(|| e.iter().sum::<f64>() / e.len() as f64)
    });
    let end_of_hold = last_hold;
    let overshoot = match (is, end_of_hold) {
        (Some(a), Some(b)) if b >= a => {
            let max = s[a..=b]
                .iter()
                .filter(|x| x.task_phase == hold || x.task_phase == contact_phase)
                .map(Sample::f_true)
                .fold(f64::NEG_INFINITY, f64::max);
            max.is_finite()
                .then(|| ((max - f_ref) / f_ref * 100.0).max(0.0))
        }
        _ => None,
    };
    let settling = match (is, end_of_hold) {
        (Some(a), Some(b)) if b >= a => {
            let band = 0.02 * f_ref;
            let last_out = s[a..=b]
                .iter()
                .rposition(|x| (x.f_true() - f_ref).abs() > band)
                .map(|i| a + i);
            match last_out {
                None => Some(0.0),
                Some(i) if i < b => Some(s[i + 1].t - s[a].t),
                Some(_) => None,
            }
        }
        _ => None,
    };
    let (mut se, mut n) = (0.0, 0usize);
    for x in s.iter().filter(|x| x.in_contact) {
        let d: f64 = (0..3)
            .map(|k| (x.f_hat_xyz[k] - x.f_true_xyz[k]).powi(2))
            .sum();
        se += d;
        n += 1;
    }
    let rmse = (n > 0).then(|| (se / n as f64).sqrt());
    Metrics {
        task_completed: run.outcome == Some(TaskOutcome::Completed),
        faults: u32::try_from(run.fault_codes.len()).unwrap_or(u32::MAX),
        f_ref_imp_n: run.inputs.f_imp_n,
        f_ref_n: f_ref,
        impact_peak_n: contact.impact_peak_n,
        impact_ratio: contact.impact_ratio,
        max_force_n: contact.max_force_n,
        approach_speed_mps: approach,
        steady_state_force_error_n: steady,
        force_overshoot_pct: overshoot,
        settling_time_s: settling,
        wrench_rmse_n: rmse,
        phase_switches: s.last().map_or(0, |x| x.phase_switches),
        false_switches: contact.false_switches,
        estimate_lag_s: contact.estimate_lag_s,
        contact_to_force_mode_s: contact.contact_to_force_mode_s,
        time_to_contact_s: contact.time_to_contact_s,
        standoff_m: contact.standoff_m,
        contact_time_s: ic.map(|i| s[i].t),
        reaction_time_s: is.map(|i| s[i].t),
    }
}
