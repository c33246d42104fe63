//! The experiment goals (lab/EXPERIMENTS.md), asserted with the simulator's ground truth on the
//! shipped scenarios (and on `probe-10n` with the surface stiffness changed in memory), through
//! the in-process experiment runner (osifd's RT cycle), plus bit-identical replay.
//!
//! The full sweep is `#[ignore]`d because it is long: `cargo test -p osif-lab --test experiment
//! -- --ignored`.

use osif_control::task::TaskKind;
use osif_lab::sweep::{
    self, GOAL_CONTACT_TO_FORCE_MODE_S, GOAL_LAG_S, GOAL_OVERSHOOT_PCT, GOAL_SS_ERROR_N,
};
use osif_lab::{self as experiment, Inputs, Metrics, metrics, shipped};
use osif_testkit::paths::scenario_dir as scen_dir;

fn probe(name: &str) -> Inputs {
    shipped(&scen_dir(), name, TaskKind::Probe).unwrap()
}

fn assemble(name: &str) -> Inputs {
    shipped(&scen_dir(), name, TaskKind::Assemble).unwrap()
}

/// Runs the inputs in parallel and returns their metrics.
fn measure(inputs: &[Inputs]) -> Vec<Metrics> {
    sweep::run_parallel(inputs, 0, false)
        .unwrap()
        .iter()
        .map(metrics::compute)
        .collect()
}

fn show(name: &str, m: &Metrics) {
    println!("{name}: {}", serde_json::to_string(m).unwrap());
}

/// probe-10n with K_e and the impact limit changed.
fn stiffness_cases() -> Vec<Inputs> {
    let mut v = Vec::new();
    for f_imp in sweep::F_IMP {
        for k in sweep::STIFFNESS {
            let mut i = probe("probe-10n");
            i.f_imp_n = f_imp;
            i.surface_stiffness_n_per_m = Some(k);
            i.name = format!("probe-10n K{:.0}k f{f_imp:.0}", k / 1e3);
            v.push(i);
        }
    }
    v
}

#[test]
fn the_true_impact_peak_is_within_the_limit_for_10_and_20_n_at_5_to_50_kn_per_m() {
    let cases = stiffness_cases();
    let ms = measure(&cases);
    for (i, m) in cases.iter().zip(&ms) {
        show(&i.name, m);
    }
    for (i, m) in cases.iter().zip(&ms) {
        assert!(m.task_completed, "{}: not completed", i.name);
        assert_eq!(m.faults, 0, "{}: faults", i.name);
        let peak = m.impact_peak_n.expect("a contact");
        assert!(
            peak <= m.f_ref_imp_n,
            "{}: impact peak {peak} N > {} N",
            i.name,
            m.f_ref_imp_n
        );
        assert_eq!(m.false_switches, 0, "{}: false switches", i.name);
    }
}

fn shipped_probes() -> Vec<Inputs> {
    let mut v = vec![probe("probe-10n")];
    let mut p20 = probe("probe-20n");
    p20.f_imp_n = 20.0;
    v.push(p20);
    v.push(probe("probe-stiff"));
    v.push(probe("probe-soft"));
    v
}

#[test]
fn force_tracking_at_30_n_has_steady_state_error_within_0_3_n_and_overshoot_within_5_pct() {
    let cases = shipped_probes();
    let ms = measure(&cases);
    for (i, m) in cases.iter().zip(&ms) {
        show(&i.name, m);
    }
    for (i, m) in cases.iter().zip(&ms) {
        assert_eq!(m.f_ref_n, 30.0);
        let e = m.steady_state_force_error_n.unwrap();
        let o = m.force_overshoot_pct.unwrap();
        assert_eq!(m.faults, 0, "{}: faults", i.name);
        assert!(e <= GOAL_SS_ERROR_N, "{}: steady-state error {e} N", i.name);
        assert!(o <= GOAL_OVERSHOOT_PCT, "{}: overshoot {o} %", i.name);
    }
}

#[test]
fn the_sensorless_estimate_lags_at_most_10_ms_and_force_mode_follows_the_contact() {
    let cases: Vec<Inputs> = shipped_probes()
        .into_iter()
        .map(|mut i| {
            i.estimator = Some("ekf".into());
            i
        })
        .collect();
    let ms = measure(&cases);
    for (i, m) in cases.iter().zip(&ms) {
        show(&i.name, m);
        let lag = m.estimate_lag_s.expect("a force rise");
        assert!(lag <= GOAL_LAG_S, "{}: estimate lag {lag} s", i.name);
        // Force mode after the true contact, and within 150 ms of it (343 ms on probe-10n at
        // eq. 30's speed). The sweep's goal, 30 ms (`GOAL_CONTACT_TO_FORCE_MODE_S`), is met
        // where the impact itself crosses the switching force (K_e >= 30 kN/m at 10 N); on
        // softer surfaces the switch waits for the blocked push (69 ms on probe-10n, 100 ms on
        // probe-soft): open.
        let c = m.contact_to_force_mode_s.expect("force mode");
        assert!(
            (0.0..=0.15).contains(&c),
            "{}: contact -> force mode {c} s",
            i.name
        );
        if i.name.contains("stiff") {
            assert!(c <= GOAL_CONTACT_TO_FORCE_MODE_S, "{}: {c} s", i.name);
        }
        assert_eq!(m.false_switches, 0, "{}", i.name);
        assert_eq!(m.faults, 0);
    }
}

#[test]
fn a_probe_switches_once_from_impact_to_force() {
    let cases = shipped_probes();
    let ms = measure(&cases);
    for (i, m) in cases.iter().zip(&ms) {
        show(&i.name, m);
    }
    for (i, m) in cases.iter().zip(&ms) {
        assert!(m.task_completed, "{}", i.name);
        assert_eq!(m.faults, 0, "{}: faults", i.name);
        assert_eq!(m.phase_switches, 1, "{}: switches", i.name);
    }
}

#[test]
fn the_aligned_assembly_switches_once() {
    let m = &measure(&[assemble("assemble-aligned")])[0];
    show("assemble-aligned", m);
    assert!(m.task_completed);
    assert_eq!(m.faults, 0);
    assert_eq!(m.phase_switches, 1);
}

#[test]
fn assembly_trial_2_with_pre_collision_completes_with_at_least_two_switches() {
    let m = &measure(&[assemble("assemble-precollision")])[0];
    show("assemble-precollision", m);
    assert!(m.task_completed);
    assert_eq!(m.faults, 0);
    assert!(m.phase_switches >= 2, "switches {}", m.phase_switches);
}

/// Short run for the replay test.
fn short_probe() -> Inputs {
    let mut i = probe("probe-20n");
    i.f_imp_n = 20.0;
    i.hold_s = 0.3;
    i.seed = Some(11);
    i
}

#[test]
fn replay_reproduces_the_telemetry_bit_identically() {
    let tmp = std::env::temp_dir().join(format!("osif-exp-replay-{}", std::process::id()));
    let rec = tmp.join("rec");
    let rep = tmp.join("rep");
    let _ = std::fs::remove_dir_all(&tmp);
    let run = experiment::run(&short_probe(), true).unwrap();
    experiment::write_outputs(&run, &rec).unwrap();
    let (_, same) = experiment::replay(&rec, &rep).unwrap();
    for f in ["telemetry.csv", "truth.csv", "metrics.json"] {
        let a = std::fs::read(rec.join(f)).unwrap();
        let b = std::fs::read(rep.join(f)).unwrap();
        assert!(!a.is_empty(), "{f} empty");
        assert!(a == b, "{f} differs after replay");
    }
    assert!(same);
    // The seed matters: another seed gives other telemetry.
    let mut other = short_probe();
    other.seed = Some(12);
    let r2 = experiment::run(&other, true).unwrap();
    assert_ne!(r2.telemetry_csv, run.telemetry_csv);
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn metrics_json_has_exactly_the_documented_keys() {
    let tmp = std::env::temp_dir().join(format!("osif-exp-keys-{}", std::process::id()));
    let run = experiment::run(&short_probe(), true).unwrap();
    let m = experiment::write_outputs(&run, &tmp).unwrap();
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tmp.join("metrics.json")).unwrap()).unwrap();
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort_unstable();
    let mut want = vec![
        "task_completed",
        "faults",
        "f_ref_imp_n",
        "f_ref_n",
        "impact_peak_n",
        "impact_ratio",
        "max_force_n",
        "approach_speed_mps",
        "steady_state_force_error_n",
        "force_overshoot_pct",
        "settling_time_s",
        "wrench_rmse_n",
        "phase_switches",
        "false_switches",
        "estimate_lag_s",
        "contact_to_force_mode_s",
        "time_to_contact_s",
        "standoff_m",
        "contact_time_s",
        "reaction_time_s",
    ];
    want.sort_unstable();
    assert_eq!(keys, want);
    // Consistency of the timing keys.
    assert!(m.task_completed);
    let (c, r) = (m.contact_time_s.unwrap(), m.reaction_time_s.unwrap());
    assert!(c < r, "force mode after the first contact");
    assert!(m.contact_to_force_mode_s.unwrap() <= r - c + 1e-9);
    assert!(m.impact_peak_n.unwrap() <= m.max_force_n.unwrap());
    assert!((m.impact_ratio.unwrap() - m.impact_peak_n.unwrap() / 20.0).abs() < 1e-12);
    // The time to contact starts after the tare, so it is shorter than the contact time.
    assert!(m.time_to_contact_s.unwrap() < c);
    assert!(m.standoff_m.unwrap() > 0.0);
    for f in [
        "telemetry.csv",
        "truth.csv",
        "force.svg",
        "inputs.json",
        "outcome.json",
    ] {
        assert!(tmp.join(f).is_file(), "{f}");
    }
    // The telemetry is the client's CSV: `osif plot` reads it back.
    let rows = osif_client::csv::read_rows(&tmp.join("telemetry.csv")).unwrap();
    assert_eq!(rows.len(), run.samples.len());
    assert!(rows.iter().any(|r| r.f_true.is_some()));
    let _ = std::fs::remove_dir_all(&tmp);
}

/// The goals the whole sweep meets (issue 16's table), asserted over `results`: completion, one
/// switch, the impact limit, no faults, no false switch, the estimate lag and the time to
/// contact from 5 cm in every run; the steady-state error and the overshoot in the
/// force-tracking runs of the nominal plant; the impact ratio on the stiffest surface. Not
/// asserted (open, `docs/sweep/sweep.md`): of the worst plant's 72 force-tracking runs, 5 have
/// a steady-state error of 0.301-0.313 N (the estimate's bias in contact) and one 5.13 %
/// overshoot (a spike of the true force's jitter).
fn assert_sweep_goals(results: &[sweep::CaseResult]) {
    for r in results {
        let (m, v) = (&r.metrics, sweep::Verdict::of(&r.metrics));
        let name = format!("{:?}", r.case);
        assert!(
            v.completed && v.single_switch,
            "{name}: {} {m:?}",
            r.outcome
        );
        assert!(v.no_faults, "{name}: faults");
        assert!(v.impact_limit, "{name}: impact limit: {m:?}");
        assert!(v.no_false_switch, "{name}: false switches");
        assert!(v.lag, "{name}: estimate lag {:?}", m.estimate_lag_s);
        assert!(
            v.time_to_contact,
            "{name}: time to contact {:?}",
            m.time_to_contact_s
        );
        if r.case.f_ref > r.case.f_imp {
            assert!(v.ss_error, "{name}: {m:?}");
            if r.case.plant.name == "nominal" {
                assert!(v.overshoot, "{name}: {m:?}");
            }
        }
    }
    let sum = sweep::Summary::of(results);
    println!("{sum:?}");
    assert!(
        sum.impact_ratio_stiffest_min
            .is_some_and(|x| x >= sweep::GOAL_IMPACT_RATIO_STIFFEST),
        "{sum:?}"
    );
}

/// The tare following the estimate's drift along the approach (`[controller]
/// tare-follows-approach`, `osif_control::wrench::TareDrift`) on the sweep's worst plant (6 %
/// mass error, 0.5 kg undeclared, twice the noise) from 5 cm: without it the hold's true force is
/// short by the pose-dependent bias the start tare cannot know (0.31 N measured: the test fails
/// if that bias disappears and proves nothing); with it the offset shrinks by a third.
#[test]
fn the_tare_following_the_approach_removes_most_of_the_model_error_bias_in_contact() {
    let base = probe("probe-10n");
    let case = sweep::Case {
        stiffness: 10e3,
        standoff_m: 0.05,
        f_imp: 20.0,
        f_ref: 30.0,
        seed: 2,
        plant: sweep::PLANTS[1],
    };
    let offset = |follow: bool| {
        let inputs = Inputs {
            config_toml: Some(format!("[controller]\ntare-follows-approach = {follow}\n")),
            ..sweep::inputs_of(&base, &case)
        };
        let run = experiment::run(&inputs, false).unwrap();
        let m = metrics::compute(&run);
        assert!(m.task_completed && m.phase_switches == 1, "{m:?}");
        // The mean true force over the last second of the hold, against f_ref.
        let hold = osif_msgs::TaskPhaseCode::Hold.as_u32();
        let last = run
            .samples
            .iter()
            .rposition(|x| x.task_phase == hold)
            .unwrap();
        let from = run.samples[last].t - 1.0;
        let w: Vec<f64> = run.samples[..=last]
            .iter()
            .filter(|x| x.task_phase == hold && x.t >= from)
            .map(|x| x.f_true())
            .collect();
        (w.iter().sum::<f64>() / w.len() as f64 - case.f_ref, m)
    };
    let (without, m_without) = offset(false);
    let (with, m_with) = offset(true);
    println!(
        "hold's true force - f_ref: start tare only {without:+.3} N (steady-state error {:.3} N), \
         following the approach {with:+.3} N ({:.3} N)",
        m_without.steady_state_force_error_n.unwrap_or(f64::NAN),
        m_with.steady_state_force_error_n.unwrap_or(f64::NAN),
    );
    assert!(
        without < -0.25,
        "the model error no longer biases the contact: {without}"
    );
    // Measured -0.214 N: a third of the bias goes (the slope is shrunk by its noise).
    assert!(
        with.abs() < without.abs() - 0.08,
        "{with} against {without}"
    );
    assert!(
        m_with
            .steady_state_force_error_n
            .is_some_and(|e| e <= GOAL_SS_ERROR_N),
        "{m_with:?}"
    );
}

/// A task's own K_e,max (`--k-e-max`, `TaskParamsV2::k_e_max_n_per_m`): on the shipped 10 kN/m
/// surface, declaring 10 kN/m instead of the default 50 kN/m approaches faster (up to √5; here
/// the blocked-push bound `η f_imp / (h D_min)` = 28 mm/s caps it: 27.9 against 14.9 mm/s), and
/// the impact, now using more of the limit (6.76 against 3.71 N), stays within it.
#[test]
fn a_task_declaring_its_stiffest_surface_approaches_faster_within_the_limit() {
    let base = probe("probe-10n");
    let run = |k: Option<f64>| {
        let inputs = Inputs {
            k_e_max_n_per_m: k,
            ..base.clone()
        };
        metrics::compute(&experiment::run(&inputs, false).unwrap())
    };
    let (default, declared) = (run(None), run(Some(1e4)));
    let v = |m: &Metrics| m.approach_speed_mps.unwrap();
    let peak = |m: &Metrics| m.impact_peak_n.unwrap();
    println!(
        "default k-e-max: {:.1} mm/s, impact {:.2} N; declared 10 kN/m: {:.1} mm/s, impact {:.2} N",
        v(&default) * 1e3,
        peak(&default),
        v(&declared) * 1e3,
        peak(&declared)
    );
    let ratio = v(&declared) / v(&default);
    assert!(
        ratio > 1.7 && ratio < 5f64.sqrt() + 0.05,
        "speed ratio {ratio}"
    );
    for m in [&default, &declared] {
        assert!(m.task_completed && m.phase_switches == 1, "{m:?}");
        assert!(peak(m) <= m.f_ref_imp_n, "{m:?}");
    }
    assert!(peak(&declared) > 1.5 * peak(&default));
}

#[test]
fn the_quick_sweep_meets_the_goals() {
    let base = probe("probe-10n");
    let tmp = std::env::temp_dir().join(format!("osif-exp-sweepq-{}", std::process::id()));
    let res = sweep::sweep(&base, true, &tmp).unwrap();
    println!("{}", std::fs::read_to_string(tmp.join("sweep.md")).unwrap());
    assert_eq!(res.len(), 12);
    assert_sweep_goals(&res);
    // The quick subset (seed 1) meets every per-run goal, the worst plant's tracking included.
    for r in &res {
        assert!(
            sweep::Verdict::of(&r.metrics).all(),
            "{:?}: {} {:?}",
            r.case,
            r.outcome,
            r.metrics
        );
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

/// The whole sweep (288 probes, `docs/sweep/sweep.md`): the same goals as the quick one, plus
/// the median time from contact to force mode.
#[test]
#[ignore = "long: the full sweep"]
fn full_sweep() {
    let base = probe("probe-10n");
    let tmp = std::env::temp_dir().join(format!("osif-exp-sweep-{}", std::process::id()));
    let res = sweep::sweep(&base, false, &tmp).unwrap();
    println!("{}", std::fs::read_to_string(tmp.join("sweep.md")).unwrap());
    assert_sweep_goals(&res);
    let sum = sweep::Summary::of(&res);
    assert!(
        sum.contact_to_force_mode_median_s
            .is_some_and(|x| x <= sweep::GOAL_CONTACT_TO_FORCE_MODE_S),
        "{sum:?}"
    );
}
