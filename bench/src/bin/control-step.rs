//! Tail latency of `Controller::step` (criterion reports means; a 1 kHz loop lives by its
//! tail): replays a recorded probe (tare, approach, impact, force control, hold) through a
//! fresh controller until `--steps` steps (default 1e6) have been timed one by one, and
//! prints min / p50 / p90 / p99 / p99.9 / p99.99 / max and a log₂ histogram.
//!
//! `cargo run --release -p osif-bench --bin control-step -- [--steps N] [--estimator ekf|observer|sensor] [--json FILE]`

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use clap::Parser;
use osif_bench::probe_recording::record_probe;
use osif_control::controller::EstimatorKind;
use std::hint::black_box;
use std::time::Instant;

#[derive(Parser, Debug)]
#[command(about = "Tail latency of Controller::step on a recorded probe")]
struct Args {
    /// Steps to time.
    #[arg(long, default_value_t = 1_000_000)]
    steps: usize,
    /// Estimator the controller runs.
    #[arg(long, default_value = "ekf", value_parser = ["ekf", "observer", "sensor"])]
    estimator: String,
    /// Also write the figures as JSON.
    #[arg(long)]
    json: Option<std::path::PathBuf>,
}

fn main() {
    let args = Args::parse();
    let est = match args.estimator.as_str() {
        "observer" => EstimatorKind::Observer,
        "sensor" => EstimatorKind::Sensor,
        _ => EstimatorKind::Ekf,
    };
    let cycles = 12_000;
    eprintln!(
        "recording a {cycles}-cycle probe on the simulated Panda ({})...",
        est.as_str()
    );
    let rec = record_probe(est, cycles).unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(2)
    });
    let mut samples: Vec<u32> = Vec::with_capacity(args.steps);
    let mut replays = 0;
    let mut out = *rec.controller.last_output();
    while samples.len() < args.steps {
        let mut ctrl = rec.controller.clone();
        replays += 1;
        for (k, input) in rec.inputs.iter().enumerate() {
            if samples.len() == args.steps {
                break;
            }
            if k == rec.start_cycle {
                ctrl.start_task(rec.task).unwrap();
            }
            let t0 = Instant::now();
            ctrl.step(black_box(input), &mut out);
            let ns = t0.elapsed().as_nanos();
            black_box(&out);
            samples.push(u32::try_from(ns).unwrap_or(u32::MAX));
        }
        if replays % 10 == 0 {
            eprintln!("  {} / {} steps", samples.len(), args.steps);
        }
    }
    let mut sorted = samples.clone();
    sorted.sort_unstable();
    let q = |p: f64| f64::from(sorted[((sorted.len() - 1) as f64 * p).round() as usize]) / 1e3;
    let figures = [
        ("min", q(0.0)),
        ("p50", q(0.5)),
        ("p90", q(0.9)),
        ("p99", q(0.99)),
        ("p999", q(0.999)),
        ("p9999", q(0.9999)),
        ("max", q(1.0)),
    ];
    println!(
        "Controller::step ({} estimator), {} steps over {} replays of a {}-cycle probe:",
        est.as_str(),
        sorted.len(),
        replays,
        rec.inputs.len()
    );
    for (name, v) in figures {
        println!("  {name:>6}: {v:8.2} µs");
    }
    println!("  histogram (µs, log2 buckets):");
    let mut buckets = [0usize; 32];
    for &s in &samples {
        let us = (s / 1000).max(1);
        buckets[(31 - us.leading_zeros()) as usize] += 1;
    }
    for (i, n) in buckets.iter().enumerate().filter(|(_, n)| **n > 0) {
        println!(
            "  [{:>6}, {:>6}) {:>9}  {:.5} %",
            1u64 << i,
            1u64 << (i + 1),
            n,
            100.0 * *n as f64 / samples.len() as f64
        );
    }
    let goal_ok = q(0.5) <= 10.0 && q(0.999) <= 25.0;
    println!(
        "  goal (median <= 10 µs, p99.9 <= 25 µs): {}",
        if goal_ok { "met" } else { "NOT met" }
    );
    if let Some(path) = args.json {
        let obj: serde_json::Map<String, serde_json::Value> = figures
            .iter()
            .map(|(k, v)| (format!("{k}_us"), serde_json::json!(v)))
            .chain([
                ("steps".to_string(), serde_json::json!(sorted.len())),
                ("estimator".to_string(), serde_json::json!(est.as_str())),
            ])
            .collect();
        std::fs::write(&path, serde_json::to_string_pretty(&obj).unwrap()).unwrap();
    }
}
