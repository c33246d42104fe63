//! The tuning record of the EKF: the same sensorless probe with the EKF's
//! process noise (`wrench_walk` and `tau_floor`, the random walk that lets `tau_ext` move)
//! scaled in memory, measuring the estimate's lag during the force rise against its noise.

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
    /// The estimate's lag behind the true force during the rise (`estimate_lag_s`), s.
    pub estimate_lag_s: Option<f64>,
    /// RMS of f̂_z − f_z over the approach before the first contact (free space), N.
    pub free_space_noise_n: Option<f64>,
    /// RMS of |f̂ − f| in contact, N.
    pub wrench_rmse_n: Option<f64>,
    pub impact_peak_n: Option<f64>,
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
        estimate_lag_s: m.estimate_lag_s,
        free_space_noise_n: free_space_noise(&r.samples),
        wrench_rmse_n: m.wrench_rmse_n,
        impact_peak_n: m.impact_peak_n,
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
        .filter_map(|p| Some((p.free_space_noise_n?, p.estimate_lag_s? * 1e3)))
        .collect();
    xy_svg(
        svg,
        "EKF tuning: estimate lag vs free-space estimate noise (process noise x0.01 .. x10)",
        "free-space noise of f_hat_z, RMS (N)",
        "estimate lag (ms)",
        &[Series {
            label: "EKF, process-noise scalings".into(),
            points: pts,
            markers: true,
        }],
    )?;
    let mut s = String::from(
        "| process-noise scale | estimate lag (ms) | free-space noise RMS (N) | \
wrench RMSE in contact (N) | impact peak (N) | switches | completed |\n|---|---|---|---|---|---|---|\n",
    );
    for p in points {
        let o =
            |v: Option<f64>, k: f64, n: usize| v.map_or("-".into(), |x| format!("{:.*}", n, x * k));
        let _ = writeln!(
            s,
            "| {}{} | {} | {} | {} | {} | {} | {} |",
            p.scale,
            if (p.scale - 1.0).abs() < 1e-12 {
                " (default)"
            } else {
                ""
            },
            o(p.estimate_lag_s, 1e3, 1),
            o(p.free_space_noise_n, 1.0, 3),
            o(p.wrench_rmse_n, 1.0, 3),
            o(p.impact_peak_n, 1.0, 2),
            p.phase_switches,
            p.completed
        );
    }
    Ok(s)
}
