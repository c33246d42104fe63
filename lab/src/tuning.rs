//! The tuning record of the EKF: the same sensorless probe with the EKF's
//! process noise (`wrench_walk` and `tau_floor`, the random walk that lets `tau_ext` move)
//! scaled in memory, measuring the contact-detection delay against the estimate's noise.

use std::fmt::Write as _;
use std::path::Path;

use crate::chart::{Series, xy_svg};
use crate::{ExperimentError, Inputs, Run, Sample};
use osif_msgs::TaskPhaseCode;

/// The process-noise scalings tried (1 = the shipped default).
pub const SCALES: [f64; 6] = [0.01, 0.1, 0.3, 1.0, 3.0, 10.0];

/// One point of the tuning curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TuningPoint {
    pub scale: f64,
    /// α > α_min minus true force ≥ switching force, s.
    pub detection_delay_s: Option<f64>,
    /// RMS of f̂_z − f_z over the approach before the first contact (free space), N.
    pub free_space_noise_n: Option<f64>,
    /// RMS of |f̂ − f| in contact, N.
    pub wrench_rmse_n: Option<f64>,
    pub peak_impact_force_n: f64,
    pub phase_switches: u32,
    pub completed: bool,
}

/// RMS of the z-force estimate error during the approach, before the first contact.
#[must_use]
pub fn free_space_noise(s: &[Sample]) -> Option<f64> {
    let approach = TaskPhaseCode::Approach.as_u32();
    let end = s.iter().position(|x| x.f_true() > 0.0).unwrap_or(s.len());
    let v: Vec<f64> = s[..end]
        .iter()
        .filter(|x| x.task_phase == approach)
        .map(|x| x.f_hat_xyz[2] - x.f_true_xyz[2])
        .collect();
    (!v.is_empty()).then(|| (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt())
}

/// A tuning point from a run.
#[must_use]
pub fn point_of(scale: f64, r: &Run) -> TuningPoint {
    let m = crate::metrics::compute(r);
    TuningPoint {
        scale,
        detection_delay_s: m.detection_delay_s,
        free_space_noise_n: free_space_noise(&r.samples),
        wrench_rmse_n: m.wrench_rmse_n,
        peak_impact_force_n: m.peak_impact_force_n,
        phase_switches: m.phase_switches,
        completed: m.task_completed,
    }
}

/// Runs the scalings on `base` (EKF forced) in parallel.
pub fn run(base: &Inputs) -> Result<Vec<TuningPoint>, ExperimentError> {
    let inputs: Vec<Inputs> = SCALES
        .iter()
        .map(|&s| Inputs {
            name: format!("{} ekf x{s}", base.name),
            estimator: Some("ekf".into()),
            ekf_process_noise_scale: Some(s),
            ..base.clone()
        })
        .collect();
    let runs = crate::sweep::run_parallel(&inputs, 0, false)?;
    Ok(SCALES
        .iter()
        .zip(&runs)
        .map(|(&s, r)| point_of(s, r))
        .collect())
}

/// The plot (`ekf-tuning.svg`) and the Markdown table.
pub fn write(points: &[TuningPoint], svg: &Path) -> Result<String, ExperimentError> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter_map(|p| Some((p.free_space_noise_n?, p.detection_delay_s? * 1e3)))
        .collect();
    xy_svg(
        svg,
        "EKF tuning: detection delay vs free-space estimate noise (process noise x0.01 .. x10)",
        "free-space noise of f_hat_z, RMS (N)",
        "detection delay (ms)",
        &[Series {
            label: "EKF, process-noise scalings".into(),
            points: pts,
            markers: true,
        }],
    )?;
    let mut s = String::from(
        "| process-noise scale | detection delay (ms) | free-space noise RMS (N) | \
wrench RMSE in contact (N) | peak impact (N) | switches | completed |\n|---|---|---|---|---|---|---|\n",
    );
    for p in points {
        let o =
            |v: Option<f64>, k: f64, n: usize| v.map_or("-".into(), |x| format!("{:.*}", n, x * k));
        let _ = writeln!(
            s,
            "| {}{} | {} | {} | {} | {:.2} | {} | {} |",
            p.scale,
            if (p.scale - 1.0).abs() < 1e-12 {
                " (default)"
            } else {
                ""
            },
            o(p.detection_delay_s, 1e3, 1),
            o(p.free_space_noise_n, 1.0, 3),
            o(p.wrench_rmse_n, 1.0, 3),
            p.peak_impact_force_n,
            p.phase_switches,
            p.completed
        );
    }
    Ok(s)
}
