//! A task's contact figures of merit, from ground truth (the simulator's true contact force,
//! `f_true_z_n`) where the recording has it. One implementation for the `osif probe` /
//! `assemble` / `demo` summaries, the experiments (`osif-lab`) and the paper report.
//!
//! Every window is defined on the true force, so a metric can show the failure it names:
//! * `impact_peak_n`: the largest true force over the impact transient, from the first contact
//!   (true force > [`CONTACT_N`]) for [`IMPACT_WINDOW_S`], extended to the first local maximum
//!   of the true force when that comes later and before the force first reaches f_ref. It does
//!   not end at the switch to force mode (that comes when the *estimate* crosses the switching
//!   force, so a peak measured up to it cannot exceed ~5 N whatever the limit).
//! * `impact_ratio` = impact_peak / f_imp: ≤ 1 meets the limit; near 1 uses the speed it allows.
//! * `max_force_n`: the largest true force over the whole recording (with f_ref < f_imp the
//!   clean check of the limit).
//! * `estimate_lag_s`: the shift τ ∈ [0, 100 ms] (1 ms steps) minimising the mean squared
//!   difference between f̂(t) and f_true(t − τ), over t from the first contact until the true
//!   force first reaches 0.8 f_ref. Noise adds the same to every τ, so it does not bias τ (a
//!   threshold-crossing delay is noise divided by slope and scores better with more noise).
//! * `contact_to_force_mode_s`: the first force-mode cycle minus the first cycle with true
//!   force ≥ [`CONTACT_DETECT_N`]; negative when force mode came first (then
//!   `false_switches` is ≥ 1).
//! * `false_switches`: entries into force mode while the true force is below
//!   [`FALSE_SWITCH_N`].
//! * `time_to_contact_s`: from the end of the tare (the first cycle after the tare phase) to
//!   the first contact; `standoff_m` the TCP travel (|Δz|) over the same interval.

use osif_msgs::{ModeCode, TaskPhaseCode};

use crate::csv::Row;

/// A true force above this is a contact, N.
pub const CONTACT_N: f64 = 0.1;
/// The impact transient lasts at least this long after the first contact, s.
pub const IMPACT_WINDOW_S: f64 = 0.05;
/// `contact_to_force_mode_s` starts when the true force first reaches this, N.
pub const CONTACT_DETECT_N: f64 = 0.5;
/// An entry into force mode while the true force is below this is a false switch, N.
pub const FALSE_SWITCH_N: f64 = 1.0;
/// Largest estimate lag searched, s.
pub const MAX_LAG_S: f64 = 0.1;
/// The lag window ends when the true force first reaches this fraction of f_ref.
pub const LAG_WINDOW_FRAC: f64 = 0.8;

/// What one task achieved. `None`: the recording has no ground truth, or the event the
/// metric needs did not happen (no contact, no force mode, no hold).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TaskMetrics {
    /// Largest true force over the impact transient, N.
    pub impact_peak_n: Option<f64>,
    /// `impact_peak_n / f_imp`.
    pub impact_ratio: Option<f64>,
    /// Largest true force over the recording, N.
    pub max_force_n: Option<f64>,
    /// Lag of the force estimate behind the true force during the rise, s.
    pub estimate_lag_s: Option<f64>,
    /// True force ≥ 0.5 N → first force-mode cycle, s.
    pub contact_to_force_mode_s: Option<f64>,
    /// Entries into force mode while the true force was below 1 N (0 without ground truth).
    pub false_switches: u32,
    /// End of the tare → first contact, s.
    pub time_to_contact_s: Option<f64>,
    /// TCP travel from the end of the tare to the first contact, m.
    pub standoff_m: Option<f64>,
    /// Mean |f − f_ref| over the last second of the hold phase, N (true force; the estimate
    /// when the recording has no ground truth).
    pub final_force_error_n: Option<f64>,
    /// Whether `final_force_error_n` is from the true force.
    pub error_is_true: bool,
    /// Impact↔force switches (the last `phase_switches`).
    pub switches: u32,
}

/// Computes [`TaskMetrics`] of a task with impact limit `f_imp` and reference force `f_ref`
/// from its rows (in time order).
#[must_use]
pub fn task_metrics(rows: &[Row], f_imp: f64, f_ref: f64) -> TaskMetrics {
    let has_truth = !rows.is_empty() && rows.iter().all(|r| r.f_true.is_some());
    let (final_force_error_n, error_is_true) = final_force_error(rows, f_ref, has_truth);
    let base = TaskMetrics {
        final_force_error_n,
        error_is_true,
        switches: rows.last().map_or(0, |r| r.phase_switches),
        ..TaskMetrics::default()
    };
    if !has_truth {
        return base;
    }
    let f = |i: usize| rows[i].f_true.unwrap_or(0.0);
    let contact = (0..rows.len()).find(|&i| f(i) > CONTACT_N);
    let impact_peak_n = contact.map(|ic| impact_peak(rows, ic, f_ref));
    let force_mode = ModeCode::Force.as_u32();
    let first_force = rows.iter().position(|r| r.mode == force_mode);
    let detect = (0..rows.len()).find(|&i| f(i) >= CONTACT_DETECT_N);
    let false_switches = (0..rows.len())
        .filter(|&i| rows[i].mode == force_mode && (i == 0 || rows[i - 1].mode != force_mode))
        .filter(|&i| f(i) < FALSE_SWITCH_N)
        .count();
    let tare_end = tare_end(rows);
    let to_contact = match (tare_end, contact) {
        (Some(a), Some(c)) if c >= a => Some((
            rows[c].time_s - rows[a].time_s,
            (rows[c].tcp_z - rows[a].tcp_z).abs(),
        )),
        _ => None,
    };
    TaskMetrics {
        impact_peak_n,
        impact_ratio: impact_peak_n.filter(|_| f_imp > 0.0).map(|p| p / f_imp),
        max_force_n: (0..rows.len()).map(f).reduce(f64::max),
        estimate_lag_s: contact.and_then(|ic| estimate_lag(rows, ic, f_ref)),
        contact_to_force_mode_s: match (detect, first_force) {
            (Some(d), Some(s)) => Some(rows[s].time_s - rows[d].time_s),
            _ => None,
        },
        false_switches: u32::try_from(false_switches).unwrap_or(u32::MAX),
        time_to_contact_s: to_contact.map(|(t, _)| t),
        standoff_m: to_contact.map(|(_, d)| d),
        ..base
    }
}

/// The largest true force over the impact window that starts at the contact index `ic`.
fn impact_peak(rows: &[Row], ic: usize, f_ref: f64) -> f64 {
    let f = |i: usize| rows[i].f_true.unwrap_or(0.0);
    let t_end = rows[ic].time_s + IMPACT_WINDOW_S;
    let mut end = (ic..rows.len())
        .take_while(|&i| rows[i].time_s <= t_end + 1e-9)
        .last()
        .unwrap_or(ic);
    let reaches_ref = (ic..rows.len()).find(|&i| f(i) >= f_ref);
    // The first local maximum of the true force after the contact.
    let first_max =
        (ic + 1..rows.len().saturating_sub(1)).find(|&i| f(i) >= f(i - 1) && f(i) > f(i + 1));
    if let Some(m) = first_max
        && m > end
        && reaches_ref.is_none_or(|r| m < r)
    {
        end = m;
    }
    (ic..=end).map(f).fold(0.0, f64::max)
}

/// The end of the tare: the first row after the last tare row that precedes the contact
/// phases (a recording that starts after the tare starts at its first row).
fn tare_end(rows: &[Row]) -> Option<usize> {
    let tare = TaskPhaseCode::Tare.as_u32();
    match rows.iter().position(|r| r.task_phase == tare) {
        Some(first) => (first..rows.len()).find(|&i| rows[i].task_phase != tare),
        None => (!rows.is_empty()).then_some(0),
    }
}

/// The true force at time `t` (linear interpolation; `None` before the first row).
fn f_true_at(rows: &[Row], t: f64) -> Option<f64> {
    let i = rows.partition_point(|r| r.time_s <= t);
    if i == 0 {
        return None;
    }
    let a = &rows[i - 1];
    let fa = a.f_true?;
    match rows.get(i) {
        Some(b) if b.time_s > a.time_s => {
            let w = (t - a.time_s) / (b.time_s - a.time_s);
            Some(fa + w * (b.f_true? - fa))
        }
        _ => Some(fa),
    }
}

/// The estimate's lag behind the true force over the rise (see the module docs).
fn estimate_lag(rows: &[Row], ic: usize, f_ref: f64) -> Option<f64> {
    let f = |i: usize| rows[i].f_true.unwrap_or(0.0);
    let end = (ic..rows.len()).find(|&i| f(i) >= LAG_WINDOW_FRAC * f_ref)?;
    let window = &rows[ic..end];
    if window.len() < 10 {
        return None;
    }
    let steps = (MAX_LAG_S * 1e3).round() as u32;
    (0..=steps)
        .filter_map(|k| {
            let tau = f64::from(k) * 1e-3;
            let (mut se, mut n) = (0.0, 0u32);
            for r in window {
                if let Some(ft) = f_true_at(rows, r.time_s - tau) {
                    se += (r.f_hat - ft).powi(2);
                    n += 1;
                }
            }
            (n > 0 && se.is_finite()).then(|| (tau, se / f64::from(n)))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(tau, _)| tau)
}

/// Mean |f − f_ref| over the last second of the hold phase (the true force when every row
/// has it, else the estimate).
fn final_force_error(rows: &[Row], f_ref: f64, has_truth: bool) -> (Option<f64>, bool) {
    let hold = TaskPhaseCode::Hold.as_u32();
    let force = |r: &Row| if has_truth { r.f_true } else { Some(r.f_hat) };
    let err = rows
        .iter()
        .rev()
        .find(|r| r.task_phase == hold)
        .and_then(|last| {
            let from = last.time_s - 1.0;
            let errs: Vec<f64> = rows
                .iter()
                .filter(|r| r.task_phase == hold && r.time_s >= from && r.time_s <= last.time_s)
                .filter_map(|r| force(r).map(|f| (f - f_ref).abs()))
                .filter(|e| e.is_finite())
                .collect();
            (!errs.is_empty()).then(|| errs.iter().sum::<f64>() / errs.len() as f64)
        });
    (err, has_truth)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1 kHz probe: tare 0.2 s, approach at 10 mm/s to contact at 0.5 s, then a first-order
    /// rise to `f_ref` (a chamfer-like bump of `bump` N at 30-90 ms), force mode from
    /// `switch_s`; the estimate is the true force delayed by `lag_ms` plus a deterministic
    /// ±`noise` N wobble.
    fn trace(bump: f64, lag_ms: usize, noise: f64, switch_s: f64) -> Vec<Row> {
        let f_true = |t: f64| {
            if t < 0.5 {
                0.0
            } else {
                let s = t - 0.5;
                let rise = 30.0 * (1.0 - (-s / 0.1).exp());
                let b = if (0.03..0.09).contains(&s) {
                    bump * (std::f64::consts::PI * (s - 0.03) / 0.06).sin()
                } else {
                    0.0
                };
                rise + b
            }
        };
        (0..3000usize)
            .map(|i| {
                let t = i as f64 * 1e-3;
                let lagged = i
                    .checked_sub(lag_ms)
                    .map_or(0.0, |j| f_true(j as f64 * 1e-3));
                let phase = if t < 0.2 {
                    TaskPhaseCode::Tare
                } else if t < 0.5 {
                    TaskPhaseCode::Approach
                } else if t < 2.0 {
                    TaskPhaseCode::Contact
                } else {
                    TaskPhaseCode::Hold
                };
                Row {
                    time_s: t,
                    seq: i as u64,
                    task_phase: phase.as_u32(),
                    task_outcome: 0,
                    mode: if t >= switch_s {
                        ModeCode::Force.as_u32()
                    } else {
                        ModeCode::Impact.as_u32()
                    },
                    phase_switches: u32::from(t >= switch_s),
                    alpha: 0.0,
                    f_hat: lagged + noise * if i % 2 == 0 { 1.0 } else { -1.0 },
                    f_true: Some(f_true(t)),
                    k_t: 0.0,
                    tcp_z: if t < 0.2 {
                        0.4
                    } else {
                        0.4 - 0.01 * (t.min(0.5) - 0.2)
                    },
                }
            })
            .collect()
    }

    #[test]
    fn the_impact_peak_is_the_true_force_after_the_switch_too() {
        // The switch comes 25 ms after contact; a bump peaking 60 ms after contact is caught
        // (the window extends to the first local maximum).
        let rows = trace(12.0, 5, 0.0, 0.525);
        let m = task_metrics(&rows, 10.0, 30.0);
        let peak = m.impact_peak_n.unwrap();
        // The bump's crest, 30-90 ms after contact (beyond the 50 ms window).
        let crest = rows
            .iter()
            .filter(|r| r.time_s >= 0.53 && r.time_s <= 0.59)
            .filter_map(|r| r.f_true)
            .fold(0.0, f64::max);
        let at_50ms = 30.0 * (1.0 - (-0.051f64 / 0.1).exp());
        assert!(crest > at_50ms + 5.0, "the bump crests after the window");
        assert!((peak - crest).abs() < 1e-9, "{peak} vs {crest}");
        assert!(
            m.impact_ratio.unwrap() > 1.0,
            "the limit is exceeded: {m:?}"
        );
        assert!(m.max_force_n.unwrap() >= peak);
    }

    #[test]
    fn a_monotonic_rise_gives_the_force_at_the_end_of_the_window() {
        let m = task_metrics(&trace(0.0, 5, 0.0, 0.525), 10.0, 30.0);
        // Contact at 0.501 s, so the window ends 51 ms after the rise began.
        let at_50ms = 30.0 * (1.0 - (-0.051f64 / 0.1).exp());
        assert!((m.impact_peak_n.unwrap() - at_50ms).abs() < 0.01, "{m:?}");
    }

    #[test]
    fn the_lag_is_found_whatever_the_noise() {
        for (lag, noise) in [(0, 0.0), (8, 0.0), (8, 0.5), (20, 1.0), (60, 0.35)] {
            let m = task_metrics(&trace(0.0, lag, noise, 0.53), 10.0, 30.0);
            let got = m.estimate_lag_s.unwrap() * 1e3;
            assert!(
                (got - lag as f64).abs() <= 1.0,
                "lag {lag} ms, noise {noise}: {got} ms"
            );
        }
    }

    #[test]
    fn contact_to_force_mode_false_switches_and_time_to_contact() {
        let m = task_metrics(&trace(0.0, 5, 0.0, 0.53), 10.0, 30.0);
        // The true force reaches 0.5 N at 0.5 + 0.1 ln(30/29.5) s.
        let t05 = 0.5 + 0.1 * (30.0f64 / 29.5).ln();
        let c = m.contact_to_force_mode_s.unwrap();
        assert!((c - (0.53 - t05)).abs() <= 1.5e-3, "{c}");
        assert_eq!(m.false_switches, 0);
        let ttc = m.time_to_contact_s.unwrap();
        assert!((ttc - 0.301).abs() < 1.5e-3, "{ttc}");
        assert!((m.standoff_m.unwrap() - 0.003).abs() < 1e-4, "{m:?}");
        // A switch in free space is false, and contact_to_force_mode goes negative.
        let m = task_metrics(&trace(0.0, 5, 0.0, 0.3), 10.0, 30.0);
        assert_eq!(m.false_switches, 1);
        assert!(m.contact_to_force_mode_s.unwrap() < 0.0);
    }

    #[test]
    fn without_ground_truth_only_the_estimate_metrics_are_given() {
        let mut rows = trace(0.0, 5, 0.0, 0.53);
        for r in &mut rows {
            r.f_true = None;
        }
        let m = task_metrics(&rows, 10.0, 30.0);
        assert_eq!(m.impact_peak_n, None);
        assert_eq!(m.estimate_lag_s, None);
        assert!(!m.error_is_true);
        assert!(m.final_force_error_n.unwrap() < 0.01);
        assert_eq!(m.switches, 1);
    }
}
