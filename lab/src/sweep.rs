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
pub const GOAL_DELAY_S: f64 = 0.010;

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
    pub delay: bool,
    pub single_switch: bool,
}

impl Verdict {
    /// Judges one probe's metrics.
    #[must_use]
    pub fn of(m: &Metrics) -> Self {
        Self {
            completed: m.task_completed,
            no_faults: m.faults == 0,
            impact_limit: m.peak_impact_force_n <= m.f_ref_imp_n,
            ss_error: m
                .steady_state_force_error_n
                .is_some_and(|e| e <= GOAL_SS_ERROR_N),
            overshoot: m
                .force_overshoot_pct
                .is_some_and(|o| o <= GOAL_OVERSHOOT_PCT),
            delay: m.detection_delay_s.is_some_and(|d| d <= GOAL_DELAY_S),
            single_switch: m.phase_switches == 1,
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
            && self.delay
            && self.single_switch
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
peak_impact_force_n,peak_impact_force_est_n,approach_speed_mps,steady_state_force_error_n,\
force_overshoot_pct,settling_time_s,wrench_rmse_n,phase_switches,detection_delay_s,\
pass_impact,pass_ss_error,pass_overshoot,pass_delay,pass_single_switch,pass_all\n",
    );
    for r in results {
        let m = &r.metrics;
        let v = Verdict::of(m);
        let o = |x: Option<f64>| x.map_or_else(String::new, |x| x.to_string());
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.case.stiffness,
            r.case.height_offset_m,
            r.case.f_imp,
            r.case.seed,
            r.case.estimator,
            r.outcome,
            m.faults,
            m.peak_impact_force_n,
            m.peak_impact_force_est_n,
            o(m.approach_speed_mps),
            o(m.steady_state_force_error_n),
            o(m.force_overshoot_pct),
            o(m.settling_time_s),
            o(m.wrench_rmse_n),
            m.phase_switches,
            o(m.detection_delay_s),
            v.impact_limit,
            v.ss_error,
            v.overshoot,
            v.delay,
            v.single_switch,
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
            "peak true impact force <= f_ref_imp",
            count(&|v| v.impact_limit),
        ),
        ("steady-state error <= 0.3 N", count(&|v| v.ss_error)),
        ("overshoot <= 5 %", count(&|v| v.overshoot)),
        ("detection delay <= 10 ms", count(&|v| v.delay)),
        ("single impact -> force switch", count(&|v| v.single_switch)),
        ("all goals", count(&Verdict::all)),
    ] {
        let _ = writeln!(s, "| {name} | {c} / {n} |");
    }
    let _ = writeln!(
        s,
        "\n| K_e (kN/m) | height (mm) | f_imp (N) | seed | estimator | outcome | peak impact (N) | \
est. peak (N) | v_contact (mm/s) | ss error (N) | overshoot (%) | settling (s) | switches | \
delay (ms) | impact | ss | overshoot | delay | 1 switch |"
    );
    let _ = writeln!(s, "|{}", "---|".repeat(19));
    for r in results {
        let m = &r.metrics;
        let v = Verdict::of(m);
        let _ = writeln!(
            s,
            "| {:.0} | {:+.0} | {:.0} | {} | {} | {} | {:.2} | {:.2} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.case.stiffness / 1e3,
            r.case.height_offset_m * 1e3,
            r.case.f_imp,
            r.case.seed,
            r.case.estimator,
            r.outcome,
            m.peak_impact_force_n,
            m.peak_impact_force_est_n,
            opt(m.approach_speed_mps, 1e3, 1),
            opt(m.steady_state_force_error_n, 1.0, 3),
            opt(m.force_overshoot_pct, 1.0, 2),
            opt(m.settling_time_s, 1.0, 3),
            m.phase_switches,
            opt(m.detection_delay_s, 1e3, 1),
            pf(v.impact_limit),
            pf(v.ss_error),
            pf(v.overshoot),
            pf(v.delay),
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
Ground truth from the simulator. Goals: completed, no faults, peak impact force ≤ the impact \
limit, steady-state error ≤ {} N, overshoot ≤ {} %, detection delay ≤ {} ms, one switch.\n\n",
        results.len(),
        if quick { ", --quick" } else { "" },
        base.name,
        base.f_ref_n,
        base.hold_s,
        GOAL_SS_ERROR_N,
        GOAL_OVERSHOOT_PCT,
        GOAL_DELAY_S * 1e3
    );
    md.push_str(&to_markdown(&results));
    write_file(&out.join("sweep.md"), md.as_bytes())?;
    Ok(results)
}
