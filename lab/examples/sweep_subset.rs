//! Runs a filtered subset of the sweep (`lab/src/sweep.rs`) on `THREADS` threads (default 1)
//! and prints its goal table and the rows that miss a goal.
//!
//! `cargo run --release -p osif-lab --example sweep_subset -- [k=50] [fref=6] [plant=worst]
//! [seed=1] [d=5] [fimp=10] [threads=1] [quick]`

use osif_control::task::TaskKind;
use osif_lab::{shipped, sweep};

fn main() {
    let mut quick = false;
    let mut threads = 1usize;
    let mut filters: Vec<(String, String)> = Vec::new();
    for a in std::env::args().skip(1) {
        if a == "quick" {
            quick = true;
        } else if let Some((k, v)) = a.split_once('=') {
            if k == "threads" {
                threads = v.parse().unwrap();
            } else {
                filters.push((k.to_owned(), v.to_owned()));
            }
        }
    }
    let keep = |c: &sweep::Case| {
        filters.iter().all(|(k, v)| {
            let n: f64 = v.parse().unwrap_or(f64::NAN);
            match k.as_str() {
                "k" => (c.stiffness / 1e3 - n).abs() < 1e-9,
                "fref" => (c.f_ref - n).abs() < 1e-9,
                "fimp" => (c.f_imp - n).abs() < 1e-9,
                "d" => (c.standoff_m * 1e2 - n).abs() < 1e-9,
                "seed" => c.seed as f64 == n,
                "plant" => c.plant.name == v,
                _ => panic!("unknown filter {k}"),
            }
        })
    };
    let cases: Vec<sweep::Case> = sweep::cases(quick).into_iter().filter(keep).collect();
    let dir = osif_lab::find_scenario_dir().expect("config/scenarios");
    let base = shipped(&dir, "probe-10n", TaskKind::Probe).unwrap();
    let inputs: Vec<_> = cases.iter().map(|c| sweep::inputs_of(&base, c)).collect();
    let t0 = std::time::Instant::now();
    let runs = sweep::run_parallel(&inputs, threads, false).unwrap();
    let results: Vec<sweep::CaseResult> = cases
        .iter()
        .zip(&runs)
        .map(|(c, r)| sweep::CaseResult {
            case: c.clone(),
            metrics: osif_lab::metrics::compute(r),
            outcome: osif_lab::outcome_text(r.outcome),
        })
        .collect();
    let md = sweep::to_markdown(&results);
    let mut header = true;
    for line in md.lines() {
        if line.starts_with("| K_e") {
            header = false;
            println!("{line}");
            continue;
        }
        if header || line.ends_with("FAIL |") {
            println!("{line}");
        }
    }
    eprintln!(
        "{} cases in {:.1} s",
        results.len(),
        t0.elapsed().as_secs_f64()
    );
}
