//! `osif experiment paper`: the paper's §IX in order, in simulation with ground truth, written
//! to `DIR/report.md` with the plots and each of our figures beside the paper's value.

use std::fmt::Write as _;
use std::path::Path;

use osif_control::task::TaskKind;

use crate::chart::{Series, xy_svg};
use crate::metrics::{self, Metrics};
use crate::sweep::{self, Verdict};
use crate::{
    ExperimentError, Inputs, Run, shipped_or_builtin as shipped, tuning, write_file, write_outputs,
};

/// One named run of the report.
struct Item {
    id: &'static str,
    inputs: Inputs,
}

fn ms(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |x| format!("{:.1}", x * 1e3))
}

fn s3(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |x| format!("{x:.3}"))
}

fn f2(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |x| format!("{x:.2}"))
}

fn with(base: Inputs, f: impl FnOnce(&mut Inputs)) -> Inputs {
    let mut i = base;
    f(&mut i);
    i
}

/// "yes" when the impact peak is within the limit (and, with f_ref below it, the max force).
fn within(m: &Metrics) -> &'static str {
    let limit = m.f_ref_imp_n;
    let peak_ok = m.impact_peak_n.is_some_and(|p| p <= limit);
    let max_ok = m.f_ref_n > limit || m.max_force_n.is_some_and(|f| f <= limit);
    if peak_ok && max_ok { "yes" } else { "no" }
}

/// The report's main table row of a run.
fn metrics_row(label: &str, m: &Metrics) -> String {
    format!(
        "| {label} | {} | {} | {} / {:.0} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
        if m.task_completed { "yes" } else { "no" },
        m.faults,
        f2(m.impact_peak_n),
        m.f_ref_imp_n,
        f2(m.max_force_n),
        m.approach_speed_mps
            .map_or("-".into(), |v| format!("{:.1}", v * 1e3)),
        s3(m.steady_state_force_error_n),
        f2(m.force_overshoot_pct),
        s3(m.settling_time_s),
        s3(m.wrench_rmse_n),
        m.phase_switches,
        ms(m.estimate_lag_s),
        ms(m.contact_to_force_mode_s),
    )
}

const METRICS_HEAD: &str = "| run | completed | faults | impact peak / limit (N) | max force (N) | \
v at contact (mm/s) | ss error (N) | overshoot (%) | settling (s) | wrench RMSE (N) | switches | \
estimate lag (ms) | contact → force mode (ms) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|";

/// Fig. 4: estimate vs truth, x, y, z force over the run.
fn fig4(run: &Run, out: &Path) -> Result<(), ExperimentError> {
    let s = &run.samples;
    // The estimate with its pre-push bias removed, as §1's metrics compare it.
    let bias = crate::pushes::push_metrics(run)?.bias_n;
    let mut series = Vec::new();
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        series.push(Series {
            label: format!("f_{axis} true"),
            points: s.iter().map(|x| (x.t, x.f_true_xyz[k])).collect(),
            markers: false,
        });
        series.push(Series {
            label: format!("f_{axis} estimated (EKF)"),
            points: s.iter().map(|x| (x.t, x.f_hat_xyz[k] - bias[k])).collect(),
            markers: false,
        });
    }
    xy_svg(
        out,
        "Fig. 4: pushes on the robot in free space, EKF estimate vs ground truth (push-free)",
        "time (s)",
        "force on the robot, base frame (N)",
        &series,
    )
}

/// One case of the handoff comparison (§6): impact limit (N), surface stiffness (N/m), the
/// `handoff` option, the run's inputs.
type HandoffCase = (f64, f64, &'static str, Inputs);

/// What the report runs.
struct Plan {
    /// The named runs (one output directory each).
    items: Vec<Item>,
    handoff_cases: Vec<HandoffCase>,
    /// The sensorless `probe-10n` probe the EKF tuning (§7) scales.
    tuning_base: Inputs,
}

/// Fig. 5 as the paper ran it: impact control alone (force mode never entered), EKF, 4 s past
/// a probe's usual contact time.
fn impact_only(i: &Inputs) -> Inputs {
    with(i.clone(), |x| {
        x.estimator = Some("ekf".to_owned());
        x.impact_only = true;
        x.max_time_s = 6.0;
    })
}

/// `i` with the estimator `e`.
fn with_estimator(i: &Inputs, e: &str) -> Inputs {
    with(i.clone(), |x| x.estimator = Some(e.to_owned()))
}

impl Plan {
    fn new(scen_dir: Option<&Path>) -> Result<Self, ExperimentError> {
        let p10 = shipped(scen_dir, "probe-10n", TaskKind::Probe)?;
        let p20 = with(shipped(scen_dir, "probe-20n", TaskKind::Probe)?, |i| {
            i.f_imp_n = 20.0;
        });
        let a1 = shipped(scen_dir, "assemble-aligned", TaskKind::Assemble)?;
        let a2 = shipped(scen_dir, "assemble-precollision", TaskKind::Assemble)?;
        // §IX-D: the arm held in free space and pushed (no task).
        let push = with(shipped(scen_dir, "push-free", TaskKind::Probe)?, |i| {
            i.task = "hold".into();
            i.max_time_s = 7.0;
        });
        let est = with_estimator;
        let item = |id, inputs| Item { id, inputs };
        let items = vec![
            item("fig4-pushes-ekf", est(&push, "ekf")),
            item("fig4-pushes-observer", est(&push, "observer")),
            item("fig4-estimation-observer", est(&p10, "observer")),
            item("fig5-impact-10n", impact_only(&p10)),
            item("fig5-impact-20n", impact_only(&p20)),
            item("fig6-osif-sensorless", est(&p10, "ekf")),
            item("fig6-osif-sensor", est(&p10, "sensor")),
            item("fig7-assembly-trial1", est(&a1, "ekf")),
            item("fig7-assembly-trial2", est(&a2, "ekf")),
            item("fig7-assembly-trial1-sensor", est(&a1, "sensor")),
        ];
        Ok(Self {
            items,
            handoff_cases: handoff_cases(&est(&p10, "ekf")),
            tuning_base: est(&p10, "ekf"),
        })
    }

    /// Every run's inputs: the items, then the handoff cases.
    fn all_inputs(&self) -> Vec<Inputs> {
        let mut all: Vec<Inputs> = self.items.iter().map(|i| i.inputs.clone()).collect();
        all.extend(self.handoff_cases.iter().map(|c| c.3.clone()));
        all
    }
}

/// The handoff side by side (§6): the paper's laws vs ours, on `base` at every impact limit
/// and surface stiffness of the sweep.
fn handoff_cases(base: &Inputs) -> Vec<HandoffCase> {
    let mut cases = Vec::new();
    for &f_imp in &sweep::F_IMP {
        for &k in &sweep::STIFFNESS {
            for h in ["paper", "bumpless"] {
                cases.push((
                    f_imp,
                    k,
                    h,
                    with(base.clone(), |i| {
                        i.f_imp_n = f_imp;
                        i.surface_stiffness_n_per_m = Some(k);
                        i.handoff = Some(h.to_owned());
                        i.name = format!("probe-10n K{:.0}k f{f_imp:.0} {h}", k / 1e3);
                    }),
                ));
            }
        }
    }
    cases
}

/// The named runs and their metrics, by id.
struct Results<'a>(std::collections::BTreeMap<&'static str, (Metrics, &'a Run)>);

impl<'a> Results<'a> {
    /// Writes each item's outputs to `out/<id>` and keeps its metrics.
    fn write(items: &[Item], runs: &'a [Run], out: &Path) -> Result<Self, ExperimentError> {
        let mut m = std::collections::BTreeMap::new();
        for (it, r) in items.iter().zip(runs) {
            let mm = write_outputs(r, &out.join(it.id))?;
            m.insert(it.id, (mm, r));
        }
        Ok(Self(m))
    }

    fn get(&self, id: &str) -> Result<&(Metrics, &'a Run), ExperimentError> {
        self.0
            .get(id)
            .ok_or_else(|| ExperimentError::Setup(format!("run {id} missing")))
    }
}

/// Runs the report into `out`, on the scenarios of `scen_dir` (`None`: the built-in ones).
pub fn run_report(scen_dir: Option<&Path>, out: &Path) -> Result<String, ExperimentError> {
    std::fs::create_dir_all(out).map_err(|source| ExperimentError::Io {
        what: format!("create {}", out.display()),
        source,
    })?;
    let plan = Plan::new(scen_dir)?;
    let runs = sweep::run_parallel(&plan.all_inputs(), 0, true)?;
    let (item_runs, handoff_runs) = runs.split_at(plan.items.len());
    let res = Results::write(&plan.items, item_runs, out)?;
    fig4(
        res.get("fig4-pushes-ekf")?.1,
        &out.join("fig4-estimation.svg"),
    )?;
    let tpoints = tuning::run(&plan.tuning_base)?;
    let tuning_md = tuning::write(&tpoints, &out.join("ekf-tuning.svg"))?;

    let mut r = String::new();
    write_intro(&mut r);
    write_estimation(&mut r, &res)?;
    write_impact(&mut r, &res)?;
    write_osif_probe(&mut r, &res)?;
    write_assembly(&mut r, &res)?;
    write_timing(&mut r, &res)?;
    write_handoff(&mut r, &plan.handoff_cases, handoff_runs);
    write_tuning(&mut r, &tuning_md);
    write_summary(&mut r, &res)?;
    write_file(&out.join("report.md"), r.as_bytes())?;
    Ok(r)
}

/// The title and how the runs were made.
fn write_intro(r: &mut String) {
    let _ = writeln!(
        r,
        "# osif: the paper's experiments (Roveda et al., §IX) in simulation\n\n\
Generated by `osif experiment paper --out DIR`. Every run goes in-process and lockstep through \
the RT cycle of osifd (`osif_rt::cycle::Cycle<SimHal>`: read → start-task command → \
controller → safety guard → write), with the simulated Panda's ground truth beside the \
estimates. The default daemon configuration (the paper's §IX-B parameters, osif's defaults \
among the options: 21-state EKF, `handoff = \"bumpless\"`) unless a row says otherwise; f_ref = \
30 N, hold 2 s. Each run's directory holds `telemetry.csv` (the client CSV of every state \
message), `truth.csv`, `force.svg` (force / α / K_t), `metrics.json`, `inputs.json` (replay with \
`osif replay --out NEW DIR`).\n\n\
Times are simulated seconds since the start of the run; the task (tare, then approach) starts \
at t = 0. Force = the true contact force on the robot along +z (pressing), N.\n"
    );
}

/// §1: external wrench estimation (§IX-D, Fig. 4).
fn write_estimation(r: &mut String, res: &Results<'_>) -> Result<(), ExperimentError> {
    let ekf = crate::pushes::push_metrics(res.get("fig4-pushes-ekf")?.1)?;
    let obs = crate::pushes::push_metrics(res.get("fig4-pushes-observer")?.1)?;
    let noise = |id| -> Result<String, ExperimentError> {
        Ok(s3(tuning::free_space_noise(&res.get(id)?.1.samples)))
    };
    let _ = writeln!(
        r,
        "## 1. External wrench estimation (§IX-D, Fig. 4)\n\n\
As the paper: the impedance-controlled robot holds its pose in free space and is pushed by hand, \
here by the simulator's scheduled pushes at the TCP (`push-free`: {} pushes, up to {:.1} N, \
half-sine and trapezoid profiles in x, y and z). The estimator's static bias (model error) is \
measured over the 0.4 s before the first push and subtracted, as the daemon's tare does; the \
error is taken over each push and 0.1 s of its release. The lag is the shift of the true force \
that best matches the estimate (least squares over 0–100 ms). Goals: RMSE ≤ 1 N, lag ≤ 10 ms.\n\n\
![Fig. 4](fig4-estimation.svg)\n\n\
| estimator | wrench RMSE over the pushes (N) | lag (ms) | bias before the pushes (N) | free-space noise of f_z in a probe's approach, RMS (N) | paper |\n|---|---|---|---|---|---|\n\
| EKF (sensorless) | {:.3} | {:.0} | ({:.2}, {:.2}, {:.2}) | {} | \"high accuracy and reduced delay\" (no number) |\n\
| momentum observer | {:.3} | {:.0} | ({:.2}, {:.2}, {:.2}) | {} | – |\n",
        ekf.pushes,
        ekf.peak_true_n,
        ekf.wrench_rmse_n,
        ekf.lag_s * 1e3,
        ekf.bias_n[0],
        ekf.bias_n[1],
        ekf.bias_n[2],
        noise("fig6-osif-sensorless")?,
        obs.wrench_rmse_n,
        obs.lag_s * 1e3,
        obs.bias_n[0],
        obs.bias_n[1],
        obs.bias_n[2],
        noise("fig4-estimation-observer")?,
    );
    Ok(())
}

/// §2: optimal impact control (§IX-E, Fig. 5).
fn write_impact(r: &mut String, res: &Results<'_>) -> Result<(), ExperimentError> {
    let (i10, _) = res.get("fig5-impact-10n")?;
    let (i20, _) = res.get("fig5-impact-20n")?;
    let _ = writeln!(
        r,
        "## 2. Optimal impact control (§IX-E, Fig. 5)\n\n\
Impact control alone, as the paper ran it (force mode is never entered; 6 s, the probe does not \
complete): the approach at the impact-model speed for the limit, 10 N (`probe-10n`) and 20 N \
(`probe-20n`), then the impact law presses with its bounded blocked push. `max force` is over \
the whole run, so it includes the push after the impact.\n\n\
| limit | approach speed at contact (mm/s) | impact peak, true (N) | impact ratio | max force (N) | within the limit | paper |\n|---|---|---|---|---|---|---|\n\
| 10 N | {} | {} | {} | {} | {} | within the limit (Fig. 5) |\n\
| 20 N | {} | {} | {} | {} | {} | within the limit (Fig. 5) |\n\n\
![10 N](fig5-impact-10n/force.svg)\n![20 N](fig5-impact-20n/force.svg)\n",
        i10.approach_speed_mps
            .map_or("-".into(), |v| format!("{:.1}", v * 1e3)),
        f2(i10.impact_peak_n),
        f2(i10.impact_ratio),
        f2(i10.max_force_n),
        within(i10),
        i20.approach_speed_mps
            .map_or("-".into(), |v| format!("{:.1}", v * 1e3)),
        f2(i20.impact_peak_n),
        f2(i20.impact_ratio),
        f2(i20.max_force_n),
        within(i20),
    );
    Ok(())
}

/// §3: the OSIF probe, sensorless vs sensor-based (§IX-F, Fig. 6).
fn write_osif_probe(r: &mut String, res: &Results<'_>) -> Result<(), ExperimentError> {
    let _ = writeln!(
        r,
        "## 3. OSIF probe, sensorless vs sensor-based (§IX-F, Fig. 6)\n\n{METRICS_HEAD}"
    );
    for (label, id) in [
        ("sensorless (EKF)", "fig6-osif-sensorless"),
        ("sensor-based (joint torque sensors)", "fig6-osif-sensor"),
        ("sensorless (momentum observer)", "fig4-estimation-observer"),
    ] {
        let _ = writeln!(r, "{}", metrics_row(label, &res.get(id)?.0));
    }
    let _ = writeln!(
        r,
        "\nPaper: the sensorless controller tracks the force \"even if the measured force shows \
limited overshoots\" (no number); the sensor-based controller's delay is \"a few control steps\".\n\n\
![sensorless](fig6-osif-sensorless/force.svg)\n![sensor-based](fig6-osif-sensor/force.svg)\n"
    );
    Ok(())
}

/// §4: assembly, trials 1 and 2 (§IX-G, Figs. 7–9).
fn write_assembly(r: &mut String, res: &Results<'_>) -> Result<(), ExperimentError> {
    let (t1, _) = res.get("fig7-assembly-trial1")?;
    let (t2, _) = res.get("fig7-assembly-trial2")?;
    let _ = writeln!(
        r,
        "## 4. Assembly, trials 1 and 2 (§IX-G, Figs. 7–9)\n\n\
Trial 1: `assemble-aligned` (the gear slides onto the shaft); trial 2: `assemble-precollision` \
(the gear hits the chamfer first, slides, engages, bottoms). The force panel is Fig. 7, the α \
panel Fig. 8, the K_t panel Fig. 9 (stiffness adaptation: K_min in impact mode, in force mode \
eqs. 52-53 at α(f_ref), which is K_max at 30 N; the paper's α(f̂) reaches it at ~10 N).\n\n{METRICS_HEAD}\n{}\n{}\n{}\n\n\
| | switches (ours) | paper |\n|---|---|---|\n\
| trial 1 | {} | one switching event |\n| trial 2 | {} | multiple transitions |\n\n\
![trial 1](fig7-assembly-trial1/force.svg)\n![trial 2](fig7-assembly-trial2/force.svg)\n",
        metrics_row("trial 1 (aligned), EKF", t1),
        metrics_row("trial 2 (pre-collision), EKF", t2),
        metrics_row(
            "trial 1 (aligned), sensor",
            &res.get("fig7-assembly-trial1-sensor")?.0
        ),
        t1.phase_switches,
        t2.phase_switches,
    );
    Ok(())
}

/// §5: real impact, detected impact, control reaction (§IX-G).
fn write_timing(r: &mut String, res: &Results<'_>) -> Result<(), ExperimentError> {
    let _ = writeln!(
        r,
        "## 5. Timing: real impact, detected impact, control reaction (§IX-G)\n\n\
The paper's delay (131 ms) is reaction − real impact, which includes the time the force needs to \
rise to the switching threshold (physics: the approach speed, the stiffness and the impact law's \
push). Two measures separate that from the estimator: `contact_to_force_mode` = the first \
force-mode cycle − the first cycle with a true force ≥ 0.5 N, and `estimate_lag` = the shift of \
the true force that best matches the estimate (least squares over 0–100 ms) from the first contact \
until the true force reaches 0.8 f_ref: noise raises the fit's residual at every shift alike, so \
it cannot make the lag look shorter.\n\n\
| run | real impact (s) | control reaction (s) | reaction − real impact (ms) | contact → force mode (ms) | estimate lag (ms) | false switches |\n|---|---|---|---|---|---|---|\n\
| paper, trial 1 (hardware, sensorless) | 7.250 | 7.381 | 131 | – | – | – |"
    );
    for (label, id) in [
        ("trial 1, EKF", "fig7-assembly-trial1"),
        ("trial 1, sensor", "fig7-assembly-trial1-sensor"),
        ("trial 2, EKF", "fig7-assembly-trial2"),
        ("probe-10n, EKF", "fig6-osif-sensorless"),
        ("probe-10n, sensor", "fig6-osif-sensor"),
        ("probe-10n, observer", "fig4-estimation-observer"),
    ] {
        let x = &res.get(id)?.0;
        let d = |a: Option<f64>, b: Option<f64>| ms(a.zip(b).map(|(a, b)| a - b));
        let _ = writeln!(
            r,
            "| {label} | {} | {} | {} | {} | {} | {} |",
            s3(x.contact_time_s),
            s3(x.reaction_time_s),
            d(x.reaction_time_s, x.contact_time_s),
            ms(x.contact_to_force_mode_s),
            ms(x.estimate_lag_s),
            x.false_switches,
        );
    }
    let _ = writeln!(r);
    Ok(())
}

/// §6: the impact → force handoff, the paper's laws vs osif's, one row per case and run.
fn write_handoff(r: &mut String, handoff_cases: &[HandoffCase], handoff_runs: &[Run]) {
    let _ = writeln!(
        r,
        "\n## 6. The impact → force handoff: the paper's laws vs osif's (`handoff`)\n\n\
`probe-10n` with the surface stiffness changed in memory, EKF, f_ref = 30 N. `paper`: the \
paper's laws with the spec's runtime rules only; `bumpless` (default): bounded blocked push \
carried across the switch, velocity-form SDRE, 50 ms force-mode dwell, force mode left only \
when the estimate is back within 4 σ of its measured free-space noise (contact lost) and that \
has lasted (40 ms over the impact transient, 10 ms after it), the force-mode impedance (eqs. \
52-53) taken at α(f_ref) rather than at the noisy α(f̂), the push not raised while the \
estimate reads a lost contact, and the force model's deformation (x = -f̂/K_e) in the \
position term once f_ref is reached.\n\n\
| K_e (kN/m) | limit (N) | handoff | outcome | impact peak (N) | switches | overshoot (%) | ss error (N) | all goals |\n|---|---|---|---|---|---|---|---|---|"
    );
    for ((f_imp, k, h, _), run) in handoff_cases.iter().zip(handoff_runs) {
        let x = metrics::compute(run);
        let _ = writeln!(
            r,
            "| {:.0} | {:.0} | {h} | {} | {} | {} | {} | {} | {} |",
            k / 1e3,
            f_imp,
            crate::outcome_text(run.outcome),
            f2(x.impact_peak_n),
            x.phase_switches,
            f2(x.force_overshoot_pct),
            s3(x.steady_state_force_error_n),
            if Verdict::of(&x).all() {
                "pass"
            } else {
                "fail"
            },
        );
    }
}

/// §7: the EKF tuning record (`tuning_md`: its table).
fn write_tuning(r: &mut String, tuning_md: &str) {
    let _ = writeln!(
        r,
        "\n## 7. Tuning record: EKF estimate lag vs estimate noise\n\n\
The EKF's process noise (`wrench_walk` and `tau_floor`: how fast `tau_ext` may move per step) \
scaled in memory on the sensorless `probe-10n` probe. More process noise: a faster estimate \
(shorter lag) and more noise in free space (the noise feeds α; the force-mode exit band is \
sized from it, 4 σ, so it does not make the switch chatter). The default (×1) is the knee.\n\n{tuning_md}\n![EKF tuning](ekf-tuning.svg)\n"
    );
}

/// The summary: ours beside the paper.
fn write_summary(r: &mut String, res: &Results<'_>) -> Result<(), ExperimentError> {
    let (i10, _) = res.get("fig5-impact-10n")?;
    let (i20, _) = res.get("fig5-impact-20n")?;
    let (t1, _) = res.get("fig7-assembly-trial1")?;
    let (t2, _) = res.get("fig7-assembly-trial2")?;
    let _ = writeln!(
        r,
        "## Summary: ours beside the paper\n\n\
| quantity | paper (hardware) | osif (simulation, ground truth) |\n|---|---|---|\n\
| impact force, 10 N limit | within the limit | impact peak {} N |\n\
| impact force, 20 N limit | within the limit | impact peak {} N |\n\
| contact-detection delay, sensorless (probe-10n) | 131 ms (reaction − real impact) | {} ms (reaction − real impact); estimate lag {} ms |\n\
| contact-detection delay, sensor-based (probe-10n) | a few control steps | {} ms (reaction − real impact); estimate lag {} ms |\n\
| force tracking at 30 N, sensorless | \"limited overshoots\" | overshoot {} %, ss error {} N |\n\
| switches, assembly trial 1 | 1 | {} |\n\
| switches, assembly trial 2 | multiple | {} |\n",
        f2(i10.impact_peak_n),
        f2(i20.impact_peak_n),
        ms({
            let x = &res.get("fig6-osif-sensorless")?.0;
            x.reaction_time_s.zip(x.contact_time_s).map(|(a, b)| a - b)
        }),
        ms(res.get("fig6-osif-sensorless")?.0.estimate_lag_s),
        ms({
            let x = &res.get("fig6-osif-sensor")?.0;
            x.reaction_time_s.zip(x.contact_time_s).map(|(a, b)| a - b)
        }),
        ms(res.get("fig6-osif-sensor")?.0.estimate_lag_s),
        f2(res.get("fig6-osif-sensorless")?.0.force_overshoot_pct),
        s3(res
            .get("fig6-osif-sensorless")?
            .0
            .steady_state_force_error_n),
        t1.phase_switches,
        t2.phase_switches,
    );
    Ok(())
}
