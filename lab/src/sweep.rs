//! `osif experiment sweep`: probes built in memory from `probe-10n` over the physics a cell may
//! present, run in parallel (one `Cycle` per thread), each judged against the experiment goals
//! (lab/EXPERIMENTS.md, issue 16's table):
//!
//! * surface stiffness K_e 5, 10, 30, 50 kN/m × the surface 1, 3, 5 cm below the TCP;
//! * the task: f_imp 10 and 20 N with f_ref 30 N (force tracking), and the impact-dominated
//!   runs f_imp 10 N / f_ref 6 N and 20 N / 8 N (then the whole task must stay under f_imp);
//! * the plant: nominal (encoder noise × 1, 2 % mass error, friction × 1.0, no payload) and
//!   the worst corner (noise × 2, 6 % mass error, friction × 1.3, 0.5 kg undeclared payload);
//! * simulator seeds 1, 2, 3 (noise realisations and model-error directions).
//!
//! 288 cases; `--quick` is a 12-case subset (the softest and the stiffest surface 5 cm below,
//! seed 1, both plants, three tasks), which `lab/tests/experiment.rs` asserts.

use std::fmt::Write as _;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::{ExperimentError, Inputs, Metrics, write_file};

/// Environment stiffnesses of the sweep, N/m.
pub const STIFFNESS: [f64; 4] = [5e3, 1e4, 3e4, 5e4];
/// Impact limits of the force-tracking runs, N.
pub const F_IMP: [f64; 2] = [10.0, 20.0];
/// The surface below the TCP at the start, m.
pub const STANDOFFS: [f64; 3] = [0.01, 0.03, 0.05];
/// (f_imp, f_ref) of every task: tracking at 30 N, then the impact-dominated runs.
pub const TASKS: [(f64, f64); 4] = [(10.0, 30.0), (20.0, 30.0), (10.0, 6.0), (20.0, 8.0)];
/// Simulator seeds.
pub const SEEDS: [u64; 3] = [1, 2, 3];

/// The experiment goals (issue 16; lab/EXPERIMENTS.md).
pub const GOAL_SS_ERROR_N: f64 = 0.3;
pub const GOAL_OVERSHOOT_PCT: f64 = 5.0;
/// The EKF's lag behind the true force during the rise, s.
pub const GOAL_LAG_S: f64 = 0.010;
/// True contact (0.5 N) to the first force-mode cycle, median over the sweep, s.
pub const GOAL_CONTACT_TO_FORCE_MODE_S: f64 = 0.030;
/// Time to contact from a 5 cm standoff at f_imp 10 N, s.
pub const GOAL_TIME_TO_CONTACT_5CM_S: f64 = 5.0;
/// Impact ratio on the stiffest surface (the allowed speed is used).
pub const GOAL_IMPACT_RATIO_STIFFEST: f64 = 0.5;

/// The plant of a case.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    pub name: &'static str,
    /// Encoder and velocity noise scale.
    pub noise_scale: f64,
    pub mass_error_frac: f64,
    pub friction: f64,
    pub payload_kg: f64,
}

/// The nominal plant and the worst corner of the ranges.
pub const PLANTS: [Plant; 2] = [
    Plant {
        name: "nominal",
        noise_scale: 1.0,
        mass_error_frac: 0.02,
        friction: 1.0,
        payload_kg: 0.0,
    },
    Plant {
        name: "worst",
        noise_scale: 2.0,
        mass_error_frac: 0.06,
        friction: 1.3,
        payload_kg: 0.5,
    },
];

/// One case of the sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub stiffness: f64,
    pub standoff_m: f64,
    pub f_imp: f64,
    pub f_ref: f64,
    pub seed: u64,
    pub plant: Plant,
}

/// A case and what it measured.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseResult {
    pub case: Case,
    pub metrics: Metrics,
    pub outcome: String,
}

/// Pass/fail of each per-run goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Verdict {
    pub completed: bool,
    pub no_faults: bool,
    /// Impact peak ≤ f_imp; with f_ref below f_imp, the whole task's max force too.
    pub impact_limit: bool,
    /// Steady-state error and overshoot (the force-tracking runs; true for the others).
    pub ss_error: bool,
    pub overshoot: bool,
    /// Estimate lag ≤ [`GOAL_LAG_S`] (where the force rise gives one).
    pub lag: bool,
    pub single_switch: bool,
    pub no_false_switch: bool,
    /// From a 5 cm standoff at 10 N: time to contact ≤ [`GOAL_TIME_TO_CONTACT_5CM_S`] (true
    /// for the other runs).
    pub time_to_contact: bool,
}

impl Verdict {
    /// Judges one probe's metrics.
    #[must_use]
    pub fn of(m: &Metrics) -> Self {
        let tracking = m.f_ref_n > m.f_ref_imp_n;
        let from_5cm = m.standoff_m.is_some_and(|d| d > 0.045) && m.f_ref_imp_n <= 10.0;
        Self {
            completed: m.task_completed,
            no_faults: m.faults == 0,
            impact_limit: m.impact_peak_n.is_some_and(|p| p <= m.f_ref_imp_n)
                && (tracking || m.max_force_n.is_some_and(|f| f <= m.f_ref_imp_n)),
            ss_error: !tracking
                || m.steady_state_force_error_n
                    .is_some_and(|e| e <= GOAL_SS_ERROR_N),
            overshoot: !tracking
                || m.force_overshoot_pct
                    .is_some_and(|o| o <= GOAL_OVERSHOOT_PCT),
            // Undefined when a stiff impact alone passes 0.8 f_ref (impact-dominated runs).
            lag: m.estimate_lag_s.map_or(!tracking, |d| d <= GOAL_LAG_S),
            single_switch: m.phase_switches == 1,
            no_false_switch: m.false_switches == 0,
            time_to_contact: !from_5cm
                || m.time_to_contact_s
                    .is_some_and(|t| t <= GOAL_TIME_TO_CONTACT_5CM_S),
        }
    }

    /// Every per-run goal.
    #[must_use]
    pub fn all(&self) -> bool {
        self.completed
            && self.no_faults
            && self.impact_limit
            && self.ss_error
            && self.overshoot
            && self.lag
            && self.single_switch
            && self.no_false_switch
            && self.time_to_contact
    }

    /// (name, passed) of each goal, in table order.
    #[must_use]
    pub fn goals(&self) -> [(&'static str, bool); 9] {
        [
            ("task completed", self.completed),
            ("no faults", self.no_faults),
            (
                "impact peak ≤ f_imp (f_ref < f_imp: max force ≤ f_imp)",
                self.impact_limit,
            ),
            ("steady-state error ≤ 0.3 N (f_ref 30 N)", self.ss_error),
            ("overshoot ≤ 5 % (f_ref 30 N)", self.overshoot),
            ("estimate lag ≤ 10 ms", self.lag),
            ("exactly one impact → force switch", self.single_switch),
            ("no false switch", self.no_false_switch),
            (
                "time to contact from 5 cm ≤ 5 s (f_imp 10 N)",
                self.time_to_contact,
            ),
        ]
    }
}

/// The cases: the full design, or the `quick` subset.
#[must_use]
pub fn cases(quick: bool) -> Vec<Case> {
    let ks: &[f64] = if quick { &[5e3, 5e4] } else { &STIFFNESS };
    let standoffs: &[f64] = if quick { &[0.05] } else { &STANDOFFS };
    let tasks: &[(f64, f64)] = if quick { &TASKS[..3] } else { &TASKS };
    let seeds: &[u64] = if quick { &[1] } else { &SEEDS };
    let mut v = Vec::new();
    for &(f_imp, f_ref) in tasks {
        for &stiffness in ks {
            for &standoff_m in standoffs {
                for plant in PLANTS {
                    for &seed in seeds {
                        v.push(Case {
                            stiffness,
                            standoff_m,
                            f_imp,
                            f_ref,
                            seed,
                            plant,
                        });
                    }
                }
            }
        }
    }
    v
}

/// The inputs of a case, from `base` (probe-10n, whose surface is 3 cm below the TCP).
#[must_use]
pub fn inputs_of(base: &Inputs, c: &Case) -> Inputs {
    Inputs {
        name: format!(
            "{} K{:.0}k d{:.0}cm f{:.0}/{:.0} {} s{}",
            base.name,
            c.stiffness / 1e3,
            c.standoff_m * 1e2,
            c.f_imp,
            c.f_ref,
            c.plant.name,
            c.seed,
        ),
        f_imp_n: c.f_imp,
        f_ref_n: c.f_ref,
        seed: Some(c.seed),
        surface_stiffness_n_per_m: Some(c.stiffness),
        surface_height_offset_m: Some(0.03 - c.standoff_m),
        estimator: Some("ekf".to_owned()),
        sensor_noise_scale: Some(c.plant.noise_scale),
        mass_error_frac: Some(c.plant.mass_error_frac),
        friction: Some(c.plant.friction),
        payload_mass_kg: Some(c.plant.payload_kg),
        ..base.clone()
    }
}

/// Runs `inputs` on `threads` threads (0: the available cores), in the given order.
pub fn run_parallel(
    inputs: &[Inputs],
    threads: usize,
    record: bool,
) -> Result<Vec<crate::Run>, ExperimentError> {
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    } else {
        threads
    }
    .min(inputs.len().max(1));
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<Result<crate::Run, ExperimentError>>>> =
        Mutex::new((0..inputs.len()).map(|_| None).collect());
    std::thread::scope(|sc| {
        for _ in 0..threads {
            sc.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(inp) = inputs.get(i) else { break };
                    let r = crate::run(inp, record);
                    if let Ok(mut g) = out.lock() {
                        g[i] = Some(r);
                    }
                }
            });
        }
    });
    let v = out
        .into_inner()
        .map_err(|_| ExperimentError::Setup("a sweep thread panicked".into()))?;
    v.into_iter()
        .map(|r| r.unwrap_or_else(|| Err(ExperimentError::Setup("a case did not run".into()))))
        .collect()
}

/// Runs the cases on `base`, printing a progress line every 10 % to stderr.
pub fn run_cases(base: &Inputs, cases: &[Case]) -> Result<Vec<CaseResult>, ExperimentError> {
    let mut results = Vec::with_capacity(cases.len());
    let chunk = (cases.len() / 10).max(8);
    for part in cases.chunks(chunk) {
        let inputs: Vec<Inputs> = part.iter().map(|c| inputs_of(base, c)).collect();
        let runs = run_parallel(&inputs, 0, false)?;
        results.extend(part.iter().zip(runs).map(|(c, r)| CaseResult {
            case: c.clone(),
            metrics: crate::metrics::compute(&r),
            outcome: crate::outcome_text(r.outcome),
        }));
        eprintln!("sweep: {} / {} cases", results.len(), cases.len());
    }
    Ok(results)
}

/// The sweep-wide figures: contact → force mode (median, p95), the slowest time to contact
/// from 5 cm at 10 N, the smallest impact ratio on the stiffest surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    pub cases: usize,
    pub all_goals: usize,
    pub contact_to_force_mode_median_s: Option<f64>,
    pub contact_to_force_mode_p95_s: Option<f64>,
    pub time_to_contact_5cm_max_s: Option<f64>,
    pub impact_ratio_stiffest_min: Option<f64>,
    pub impact_ratio_max: Option<f64>,
}

fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v.get(i).copied()
}

impl Summary {
    /// Over `results`.
    #[must_use]
    pub fn of(results: &[CaseResult]) -> Self {
        let mut c2f: Vec<f64> = results
            .iter()
            .filter_map(|r| r.metrics.contact_to_force_mode_s)
            .collect();
        let max = |it: &mut dyn Iterator<Item = f64>| it.reduce(f64::max);
        let min = |it: &mut dyn Iterator<Item = f64>| it.reduce(f64::min);
        let stiffest = STIFFNESS[STIFFNESS.len() - 1];
        Self {
            cases: results.len(),
            all_goals: results
                .iter()
                .filter(|r| Verdict::of(&r.metrics).all())
                .count(),
            contact_to_force_mode_median_s: quantile(&mut c2f, 0.5),
            contact_to_force_mode_p95_s: quantile(&mut c2f, 0.95),
            time_to_contact_5cm_max_s: max(&mut results
                .iter()
                .filter(|r| r.case.standoff_m > 0.045 && r.case.f_imp <= 10.0)
                .filter_map(|r| r.metrics.time_to_contact_s)),
            impact_ratio_stiffest_min: min(&mut results
                .iter()
                .filter(|r| r.case.stiffness >= stiffest)
                .filter_map(|r| r.metrics.impact_ratio)),
            impact_ratio_max: max(&mut results.iter().filter_map(|r| r.metrics.impact_ratio)),
        }
    }
}

fn opt(v: Option<f64>, scale: f64, prec: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |x| format!("{:.*}", prec, x * scale))
}

fn pf(b: bool) -> &'static str {
    if b { "pass" } else { "FAIL" }
}

/// The CSV of the results.
#[must_use]
pub fn to_csv(results: &[CaseResult]) -> String {
    let mut s = String::from(
        "stiffness_n_per_m,standoff_m,f_ref_imp_n,f_ref_n,plant,seed,outcome,faults,\
impact_peak_n,impact_ratio,max_force_n,approach_speed_mps,time_to_contact_s,standoff_measured_m,\
steady_state_force_error_n,force_overshoot_pct,settling_time_s,wrench_rmse_n,phase_switches,\
false_switches,estimate_lag_s,contact_to_force_mode_s,pass_all\n",
    );
    for r in results {
        let m = &r.metrics;
        let o = |x: Option<f64>| x.map_or_else(String::new, |x| x.to_string());
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.case.stiffness,
            r.case.standoff_m,
            r.case.f_imp,
            r.case.f_ref,
            r.case.plant.name,
            r.case.seed,
            r.outcome,
            m.faults,
            o(m.impact_peak_n),
            o(m.impact_ratio),
            o(m.max_force_n),
            o(m.approach_speed_mps),
            o(m.time_to_contact_s),
            o(m.standoff_m),
            o(m.steady_state_force_error_n),
            o(m.force_overshoot_pct),
            o(m.settling_time_s),
            o(m.wrench_rmse_n),
            m.phase_switches,
            m.false_switches,
            o(m.estimate_lag_s),
            o(m.contact_to_force_mode_s),
            Verdict::of(m).all()
        );
    }
    s
}

/// The Markdown tables of the results: a count per goal, the sweep-wide figures, one row per
/// case.
#[must_use]
pub fn to_markdown(results: &[CaseResult]) -> String {
    let mut s = String::new();
    let n = results.len();
    let _ = writeln!(s, "| goal | passed |\n|---|---|");
    let verdicts: Vec<Verdict> = results.iter().map(|r| Verdict::of(&r.metrics)).collect();
    if let Some(first) = verdicts.first() {
        for (k, (name, _)) in first.goals().iter().enumerate() {
            let c = verdicts.iter().filter(|v| v.goals()[k].1).count();
            let _ = writeln!(s, "| {name} | {c} / {n} |");
        }
    }
    let sum = Summary::of(results);
    let _ = writeln!(s, "| every goal above | {} / {n} |", sum.all_goals);
    let _ = writeln!(
        s,
        "\n| sweep-wide figure | value | goal |\n|---|---|---|\n\
| contact → force mode, median | {} ms | ≤ {:.0} ms |\n\
| contact → force mode, p95 | {} ms | (reported) |\n\
| time to contact from 5 cm at 10 N, slowest | {} s | ≤ {:.0} s |\n\
| impact ratio on the stiffest surface, smallest | {} | ≥ {} |\n\
| impact ratio, largest | {} | ≤ 1 |",
        opt(sum.contact_to_force_mode_median_s, 1e3, 1),
        GOAL_CONTACT_TO_FORCE_MODE_S * 1e3,
        opt(sum.contact_to_force_mode_p95_s, 1e3, 1),
        opt(sum.time_to_contact_5cm_max_s, 1.0, 2),
        GOAL_TIME_TO_CONTACT_5CM_S,
        opt(sum.impact_ratio_stiffest_min, 1.0, 2),
        GOAL_IMPACT_RATIO_STIFFEST,
        opt(sum.impact_ratio_max, 1.0, 2),
    );
    let _ = writeln!(
        s,
        "\n| K_e (kN/m) | standoff (cm) | f_imp / f_ref (N) | plant | seed | outcome | impact peak (N) | \
ratio | max (N) | v_contact (mm/s) | to contact (s) | ss error (N) | overshoot (%) | switches | \
false | lag (ms) | contact→force (ms) | all goals |"
    );
    let _ = writeln!(s, "|{}", "---|".repeat(18));
    for (r, v) in results.iter().zip(&verdicts) {
        let m = &r.metrics;
        let _ = writeln!(
            s,
            "| {:.0} | {:.0} | {:.0} / {:.0} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.case.stiffness / 1e3,
            r.case.standoff_m * 1e2,
            r.case.f_imp,
            r.case.f_ref,
            r.case.plant.name,
            r.case.seed,
            r.outcome,
            opt(m.impact_peak_n, 1.0, 2),
            opt(m.impact_ratio, 1.0, 2),
            opt(m.max_force_n, 1.0, 2),
            opt(m.approach_speed_mps, 1e3, 1),
            opt(m.time_to_contact_s, 1.0, 2),
            opt(m.steady_state_force_error_n, 1.0, 3),
            opt(m.force_overshoot_pct, 1.0, 2),
            m.phase_switches,
            m.false_switches,
            opt(m.estimate_lag_s, 1e3, 0),
            opt(m.contact_to_force_mode_s, 1e3, 0),
            pf(v.all()),
        );
    }
    s
}

/// The whole sweep into `out`: `sweep.csv`, `sweep.md`.
pub fn sweep(base: &Inputs, quick: bool, out: &Path) -> Result<Vec<CaseResult>, ExperimentError> {
    let cases = cases(quick);
    let results = run_cases(base, &cases)?;
    write_file(&out.join("sweep.csv"), to_csv(&results).as_bytes())?;
    let mut md = format!(
        "# osif sweep ({} cases{})\n\nProbes built in memory from `{}` (hold {} s, EKF, the \
default configuration: impact-model approach for K_e,max 50 kN/m): surface stiffness 5–50 kN/m, \
the surface 1–5 cm below the TCP, f_imp 10 and 20 N with f_ref 30 N and the impact-dominated \
10 / 6 N and 20 / 8 N, the nominal plant and the worst corner (encoder noise × 2, 6 % mass \
error, friction × 1.3, 0.5 kg undeclared payload), seeds 1–3 (`lab/src/sweep.rs`). Ground truth \
from the simulator; the metrics are defined in lab/EXPERIMENTS.md.\n\n",
        results.len(),
        if quick { ", --quick" } else { "" },
        base.name,
        base.hold_s,
    );
    md.push_str(&to_markdown(&results));
    write_file(&out.join("sweep.md"), md.as_bytes())?;
    Ok(results)
}
