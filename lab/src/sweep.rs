//! `osif experiment sweep`: probes over environment stiffness × surface-height offset ×
//! impact limit × seed × estimator, built in memory from `probe-10n`, run in parallel (one
//! `Cycle` per thread, `std::thread`), each judged against the experiment goals
//! (lab/EXPERIMENTS.md).

use std::fmt::Write as _;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::{ExperimentError, Inputs, Metrics, write_file};

/// Environment stiffnesses of the sweep, N/m.
pub const STIFFNESS: [f64; 4] = [5e3, 1e4, 3e4, 5e4];
/// Impact limits, N.
pub const F_IMP: [f64; 2] = [10.0, 20.0];
/// Surface height offsets (+: closer to the robot), m.
pub const HEIGHTS: [f64; 3] = [-0.005, 0.0, 0.005];

/// The experiment goals for one probe (lab/EXPERIMENTS.md).
pub const GOAL_SS_ERROR_N: f64 = 0.3;
pub const GOAL_OVERSHOOT_PCT: f64 = 5.0;
/// The EKF's lag behind the true force during the rise, s.
pub const GOAL_LAG_S: f64 = 0.010;
/// True contact (0.5 N) to the first force-mode cycle, s.
pub const GOAL_CONTACT_TO_FORCE_MODE_S: f64 = 0.030;

/// One case of the sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub stiffness: f64,
    pub height_offset_m: f64,
    pub f_imp: f64,
    pub seed: u64,
    pub estimator: &'static str,
}

/// A case and what it measured.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseResult {
    pub case: Case,
    pub metrics: Metrics,
    pub outcome: String,
}

/// Pass/fail of each goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Verdict {
    pub completed: bool,
    pub no_faults: bool,
    pub impact_limit: bool,
    pub ss_error: bool,
    pub overshoot: bool,
    /// Estimate lag ≤ [`GOAL_LAG_S`].
    pub lag: bool,
    /// Contact → force mode ≤ [`GOAL_CONTACT_TO_FORCE_MODE_S`] (and not before the contact).
    pub reaction: bool,
    pub single_switch: bool,
    pub no_false_switch: bool,
}

impl Verdict {
    /// Judges one probe's metrics.
    #[must_use]
    pub fn of(m: &Metrics) -> Self {
        Self {
            completed: m.task_completed,
            no_faults: m.faults == 0,
            // With f_ref below the limit (impact-dominated runs) the whole task must stay under
            // it; otherwise the impact transient.
            impact_limit: m.impact_peak_n.is_some_and(|p| p <= m.f_ref_imp_n)
                && (m.f_ref_n > m.f_ref_imp_n || m.max_force_n.is_some_and(|f| f <= m.f_ref_imp_n)),
            ss_error: m
                .steady_state_force_error_n
                .is_some_and(|e| e <= GOAL_SS_ERROR_N),
            overshoot: m
                .force_overshoot_pct
                .is_some_and(|o| o <= GOAL_OVERSHOOT_PCT),
            lag: m.estimate_lag_s.is_some_and(|d| d <= GOAL_LAG_S),
            reaction: m
                .contact_to_force_mode_s
                .is_some_and(|d| (0.0..=GOAL_CONTACT_TO_FORCE_MODE_S).contains(&d)),
            single_switch: m.phase_switches == 1,
            no_false_switch: m.false_switches == 0,
        }
    }

    /// All goals.
    #[must_use]
    pub fn all(&self) -> bool {
        self.completed
            && self.no_faults
            && self.impact_limit
            && self.ss_error
            && self.overshoot
            && self.lag
            && self.reaction
            && self.single_switch
            && self.no_false_switch
    }
}

/// The cases: full, or `quick` (seed 1, EKF only).
#[must_use]
pub fn cases(quick: bool) -> Vec<Case> {
    let seeds: &[u64] = if quick { &[1] } else { &[1, 2] };
    let ests: &[&'static str] = if quick {
        &["ekf"]
    } else {
        &["ekf", "observer", "sensor"]
    };
    let mut v = Vec::new();
    for &estimator in ests {
        for &f_imp in &F_IMP {
            for &stiffness in &STIFFNESS {
                for &height_offset_m in &HEIGHTS {
                    for &seed in seeds {
                        v.push(Case {
                            stiffness,
                            height_offset_m,
                            f_imp,
                            seed,
                            estimator,
                        });
                    }
                }
            }
        }
    }
    v
}

/// The inputs of a case, from `base` (probe-10n).
#[must_use]
pub fn inputs_of(base: &Inputs, c: &Case) -> Inputs {
    Inputs {
        name: format!(
            "{} K{:.0}k h{:+.0}mm f{:.0} s{} {}",
            base.name,
            c.stiffness / 1e3,
            c.height_offset_m * 1e3,
            c.f_imp,
            c.seed,
            c.estimator
        ),
        f_imp_n: c.f_imp,
        seed: Some(c.seed),
        surface_stiffness_n_per_m: Some(c.stiffness),
        surface_height_offset_m: Some(c.height_offset_m),
        estimator: Some(c.estimator.to_owned()),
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

/// Runs the cases on `base`.
pub fn run_cases(base: &Inputs, cases: &[Case]) -> Result<Vec<CaseResult>, ExperimentError> {
    let inputs: Vec<Inputs> = cases.iter().map(|c| inputs_of(base, c)).collect();
    let runs = run_parallel(&inputs, 0, false)?;
    Ok(cases
        .iter()
        .zip(runs)
        .map(|(c, r)| CaseResult {
            case: c.clone(),
            metrics: crate::metrics::compute(&r),
            outcome: crate::outcome_text(r.outcome),
        })
        .collect())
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
        "stiffness_n_per_m,height_offset_m,f_ref_imp_n,seed,estimator,outcome,faults,\
impact_peak_n,impact_ratio,max_force_n,approach_speed_mps,time_to_contact_s,standoff_m,\
steady_state_force_error_n,force_overshoot_pct,settling_time_s,wrench_rmse_n,phase_switches,\
false_switches,estimate_lag_s,contact_to_force_mode_s,\
pass_impact,pass_ss_error,pass_overshoot,pass_lag,pass_reaction,pass_single_switch,\
pass_no_false_switch,pass_all\n",
    );
    for r in results {
        let m = &r.metrics;
        let v = Verdict::of(m);
        let o = |x: Option<f64>| x.map_or_else(String::new, |x| x.to_string());
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.case.stiffness,
            r.case.height_offset_m,
            r.case.f_imp,
            r.case.seed,
            r.case.estimator,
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
            v.impact_limit,
            v.ss_error,
            v.overshoot,
            v.lag,
            v.reaction,
            v.single_switch,
            v.no_false_switch,
            v.all()
        );
    }
    s
}

/// The Markdown table of the results, with a summary line per goal.
#[must_use]
pub fn to_markdown(results: &[CaseResult]) -> String {
    let mut s = String::new();
    let n = results.len();
    let count = |f: &dyn Fn(&Verdict) -> bool| {
        results
            .iter()
            .filter(|r| f(&Verdict::of(&r.metrics)))
            .count()
    };
    let _ = writeln!(s, "| goal | passed |\n|---|---|");
    for (name, c) in [
        ("task completed", count(&|v| v.completed)),
        ("no faults", count(&|v| v.no_faults)),
        (
            "impact peak <= f_imp (f_ref < f_imp: max force <= f_imp)",
            count(&|v| v.impact_limit),
        ),
        ("steady-state error <= 0.3 N", count(&|v| v.ss_error)),
        ("overshoot <= 5 %", count(&|v| v.overshoot)),
        ("estimate lag <= 10 ms", count(&|v| v.lag)),
        ("contact -> force mode <= 30 ms", count(&|v| v.reaction)),
        ("single impact -> force switch", count(&|v| v.single_switch)),
        ("no false switch", count(&|v| v.no_false_switch)),
        ("all goals", count(&Verdict::all)),
    ] {
        let _ = writeln!(s, "| {name} | {c} / {n} |");
    }
    let _ = writeln!(
        s,
        "\n| K_e (kN/m) | height (mm) | f_imp (N) | seed | estimator | outcome | impact peak (N) | \
ratio | max (N) | v_contact (mm/s) | to contact (s) | ss error (N) | overshoot (%) | settling (s) | \
switches | false | lag (ms) | contact→force (ms) | impact | ss | overshoot | lag | reaction | \
1 switch |"
    );
    let _ = writeln!(s, "|{}", "---|".repeat(24));
    for r in results {
        let m = &r.metrics;
        let v = Verdict::of(m);
        let _ = writeln!(
            s,
            "| {:.0} | {:+.0} | {:.0} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.case.stiffness / 1e3,
            r.case.height_offset_m * 1e3,
            r.case.f_imp,
            r.case.seed,
            r.case.estimator,
            r.outcome,
            opt(m.impact_peak_n, 1.0, 2),
            opt(m.impact_ratio, 1.0, 2),
            opt(m.max_force_n, 1.0, 2),
            opt(m.approach_speed_mps, 1e3, 1),
            opt(m.time_to_contact_s, 1.0, 2),
            opt(m.steady_state_force_error_n, 1.0, 3),
            opt(m.force_overshoot_pct, 1.0, 2),
            opt(m.settling_time_s, 1.0, 3),
            m.phase_switches,
            m.false_switches,
            opt(m.estimate_lag_s, 1e3, 1),
            opt(m.contact_to_force_mode_s, 1e3, 1),
            pf(v.impact_limit),
            pf(v.ss_error),
            pf(v.overshoot),
            pf(v.lag),
            pf(v.reaction),
            pf(v.single_switch),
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
        "# osif sweep ({} cases{})\n\nProbes built in memory from `{}` (f_ref = {} N, hold {} s): \
surface stiffness, surface height offset (+ = closer), impact limit, simulator seed, estimator. \
Ground truth from the simulator. Goals: completed, no faults, impact peak ≤ the impact limit, \
steady-state error ≤ {} N, overshoot ≤ {} %, estimate lag ≤ {} ms, contact → force mode ≤ {} ms, \
one switch, no false switch.\n\n",
        results.len(),
        if quick { ", --quick" } else { "" },
        base.name,
        base.f_ref_n,
        base.hold_s,
        GOAL_SS_ERROR_N,
        GOAL_OVERSHOOT_PCT,
        GOAL_LAG_S * 1e3,
        GOAL_CONTACT_TO_FORCE_MODE_S * 1e3
    );
    md.push_str(&to_markdown(&results));
    write_file(&out.join("sweep.md"), md.as_bytes())?;
    Ok(results)
}
