//! Traces one case of the sweep (`lab/src/sweep.rs`): per cycle the mode, α, the estimate and
//! the true force, the force law's push (the force integral of the velocity-form law), K_t,
//! the true TCP height and the task phase, printed every `EVERY` ms and at every switch,
//! then the case's metrics.
//!
//! `cargo run --release -p osif-lab --example trace_case -- K_kN STANDOFF_CM F_IMP F_REF
//! nominal|worst SEED [EVERY_MS] [T_FROM] [T_TO]`
//!
//! e.g. `... -- 50 5 10 6 worst 1 10` (the stiff, noisy, impact-dominated case of issue 16).

use osif_control::adapt::Mode;
use osif_control::task::TaskKind;
use osif_lab::{metrics, shipped, sweep};

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, d: f64| a.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    // `nominal`, `worst`, or a custom plant `NOISE,MASS_ERR,FRICTION,PAYLOAD_KG` (one factor
    // of the worst corner at a time).
    let plant = match a.get(4).map(String::as_str) {
        Some("nominal") => sweep::PLANTS[0],
        Some(custom) if custom.contains(',') => {
            let v: Vec<f64> = custom.split(',').map(|x| x.parse().unwrap()).collect();
            sweep::Plant {
                name: "custom",
                noise_scale: v[0],
                mass_error_frac: v[1],
                friction: v[2],
                payload_kg: v[3],
            }
        }
        _ => sweep::PLANTS[1],
    };
    let case = sweep::Case {
        stiffness: num(0, 50.0) * 1e3,
        standoff_m: num(1, 5.0) * 1e-2,
        f_imp: num(2, 10.0),
        f_ref: num(3, 6.0),
        seed: num(5, 1.0) as u64,
        plant,
    };
    let every = num(6, 10.0).max(1.0) as u64;
    let (t_from, t_to) = (num(7, 0.0), num(8, 1e9));
    let dir = osif_lab::find_scenario_dir().expect("config/scenarios");
    // A shipped scenario's name instead of K_kN: that scenario as shipped (assemble-* run the
    // assemble task), with the other arguments ignored but EVERY_MS, T_FROM, T_TO.
    let inputs = match a.first() {
        Some(name) if name.parse::<f64>().is_err() => {
            let kind = if name.starts_with("assemble") {
                TaskKind::Assemble
            } else {
                TaskKind::Probe
            };
            shipped(&dir, name, kind).unwrap()
        }
        _ => sweep::inputs_of(&shipped(&dir, "probe-10n", TaskKind::Probe).unwrap(), &case),
    };
    // TRACE_ESTIMATOR=sensor|observer|ekf overrides the estimator (which noise path is whose).
    let inputs = match std::env::var("TRACE_ESTIMATOR") {
        Ok(e) => osif_lab::Inputs {
            estimator: Some(e),
            ..inputs
        },
        Err(_) => inputs,
    };
    println!("# {}", inputs.name);
    println!(
        "#      t mode   alpha   f_hat  f_true    push     k_t      d_t   z_true_mm  vz_mm/s phase fb"
    );
    let mut k = 0u64;
    let mut prev_mode = Mode::Impact;
    let mut exit_band = 0.0;
    let mut drift = (0.0, 0.0, 0.0, false);
    let run = osif_lab::run_observed(&inputs, false, |s, c| {
        let ax = c.last_output().axis;
        exit_band = c.axis().exit_force();
        let d = c.tare_drift();
        if d.active() {
            drift = (d.slope().z, d.fitted_slope().z, d.points(), d.frozen());
        }
        let switched = ax.mode != prev_mode;
        prev_mode = ax.mode;
        if s.t >= t_from && s.t <= t_to && (k.is_multiple_of(every) || switched) {
            println!(
                "{:8.3} {} {:7.3} {:7.3} {:7.3} {:7.3} {:8.1} {:8.1} {:10.3} {:8.2} {:5} {}{}",
                s.t,
                if ax.mode == Mode::Force { "F" } else { "I" },
                s.alpha,
                s.f_hat,
                s.f_true(),
                ax.push,
                ax.k_t,
                ax.d_t,
                s.z_true * 1e3,
                s.vz_true * 1e3,
                s.task_phase,
                if ax.sdre_fallback.is_some() { "fb" } else { "" },
                if switched { "  <- switch" } else { "" },
            );
        }
        k += 1;
    })
    .unwrap();
    let m = metrics::compute(&run);
    // The last second of the hold split into the mean offset (bias) and the jitter around it,
    // for the true force and the estimate.
    let hold = osif_msgs::TaskPhaseCode::Hold.as_u32();
    if let Some(last) = run.samples.iter().rposition(|x| x.task_phase == hold) {
        let from = run.samples[last].t - 1.0;
        let w: Vec<_> = run.samples[..=last]
            .iter()
            .filter(|x| x.task_phase == hold && x.t >= from)
            .collect();
        let n = w.len() as f64;
        let stats = |f: &dyn Fn(&osif_lab::Sample) -> f64| {
            let mean = w.iter().map(|x| f(x)).sum::<f64>() / n;
            let sd = (w.iter().map(|x| (f(x) - mean).powi(2)).sum::<f64>() / n).sqrt();
            (mean - case.f_ref, sd)
        };
        let (bt, st) = stats(&|x| x.f_true());
        let (bh, sh) = stats(&|x| x.f_hat);
        println!(
            "# last second of hold: true force offset {bt:+.3} N sd {st:.3} N; estimate offset {bh:+.3} N sd {sh:.3} N"
        );
    }
    println!(
        "# outcome {} switches {} fallbacks {} exit band {:.3} N",
        osif_lab::outcome_text(run.outcome),
        m.phase_switches,
        run.sdre_fallbacks,
        exit_band
    );
    println!(
        "# tare drift: slope z {:.3} N/m (fitted {:.3}) from {} points (frozen {})",
        drift.0, drift.1, drift.2, drift.3
    );
    println!("# {}", serde_json::to_string(&m).unwrap());
}
