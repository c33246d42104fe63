//! Tail latency of `Controller::step` (criterion reports means; a 1 kHz loop lives by its
//! tail): replays a recorded probe (tare, approach, impact, force control, hold) through a
//! fresh controller until `--steps` steps (default 1e6) have been timed one by one, and
//! prints min / p50 / p90 / p99 / p99.9 / p99.99 / max and a log₂ histogram.
//!
//! `cargo run --release -p osif-bench --bin control-step -- [--steps N] [--estimator ekf|observer|sensor] [--json FILE]`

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
    // Per recorded cycle, the fastest of its replays: the step's own work with the machine's
    // interruptions (timer ticks, host stalls, cache refills after them) filtered out.
    let mut fastest = vec![u32::MAX; rec.inputs.len()];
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
            let ns = u32::try_from(ns).unwrap_or(u32::MAX);
            fastest[k] = fastest[k].min(ns);
            samples.push(ns);
        }
        if replays % 10 == 0 {
            eprintln!("  {} / {} steps", samples.len(), args.steps);
        }
    }
    let figures = quantiles(&samples);
    println!(
        "Controller::step ({} estimator), {} steps over {} replays of a {}-cycle probe:",
        est.as_str(),
        samples.len(),
        replays,
        rec.inputs.len()
    );
    print_figures(&figures);
    print_histogram(&samples);
    let (p50, p999) = (figures[1].1, figures[4].1);
    let goal_ok = p50 <= 10.0 && p999 <= 25.0;
    println!(
        "  goal (median <= 10 µs, p99.9 <= 25 µs): {}",
        if goal_ok { "met" } else { "NOT met" }
    );

    // What is the step's and what is the machine's: the work-only tail (fastest replay of each
    // recorded cycle) and a fixed workload of the same median, timed the same way in this run.
    // (Cycles never replayed, when --steps is shorter than the recording, are left out.)
    fastest.retain(|&ns| ns != u32::MAX);
    let work = quantiles(&fastest);
    println!(
        "work only (fastest of {replays} replays per recorded cycle, {} cycles):",
        fastest.len()
    );
    print_figures(&work);
    let anchor = fixed_work_anchor(p50, samples.len());
    println!(
        "anchor: a fixed workload of the same median ({} steps), timed the same way:",
        anchor.len()
    );
    let anchor_figures = quantiles(&anchor);
    print_figures(&anchor_figures);
    println!(
        "  step p99.9 {:.2} µs = work-only p99.9 {:.2} µs + machine noise (fixed workload p99.9 - p50 = {:.2} µs)",
        p999,
        work[4].1,
        anchor_figures[4].1 - anchor_figures[1].1
    );
    let gaps = interruption_scan(2.0);
    println!(
        "machine: this core taken away while spinning on the clock for 2 s (gaps per second):"
    );
    for (lo, rate) in &gaps {
        println!("  >= {lo:>4} µs: {rate:9.1} /s");
    }
    // A step of duration T is hit by a gap >= g with probability ~ rate(>= g) * T: when that
    // exceeds 0.1 %, the p99.9 is at least T + g whatever the step computes.
    let t = work[1].1 * 1e-6;
    if let Some((g, r)) = gaps.iter().rev().find(|(_, r)| r * t > 1e-3) {
        println!(
            "  a {:.1} µs step meets a gap >= {g} µs in {:.2} % of steps (> 0.1 %): p99.9 >= {:.1} µs is the machine's",
            work[1].1,
            100.0 * r * t,
            work[1].1 + f64::from(*g)
        );
    }
    if let Some(path) = args.json {
        let section = |f: &[(&str, f64)]| -> serde_json::Value {
            f.iter()
                .map(|(k, v)| (format!("{k}_us"), serde_json::json!(v)))
                .collect::<serde_json::Map<_, _>>()
                .into()
        };
        let mut obj = match section(&figures) {
            serde_json::Value::Object(m) => m,
            _ => unreachable!(),
        };
        obj.insert("steps".into(), serde_json::json!(samples.len()));
        obj.insert("estimator".into(), serde_json::json!(est.as_str()));
        obj.insert("work_only".into(), section(&work));
        obj.insert("fixed_work_anchor".into(), section(&anchor_figures));
        obj.insert(
            "machine_gaps_per_s".into(),
            gaps.iter()
                .map(|(lo, r)| (format!("ge_{lo}_us"), serde_json::json!(r)))
                .collect::<serde_json::Map<_, _>>()
                .into(),
        );
        std::fs::write(&path, serde_json::to_string_pretty(&obj).unwrap()).unwrap();
    }
}

/// min / p50 / p90 / p99 / p99.9 / p99.99 / max in µs of samples in ns.
fn quantiles(samples: &[u32]) -> [(&'static str, f64); 7] {
    let mut sorted = samples.to_vec();
    sorted.sort_unstable();
    let q = |p: f64| f64::from(sorted[((sorted.len() - 1) as f64 * p).round() as usize]) / 1e3;
    [
        ("min", q(0.0)),
        ("p50", q(0.5)),
        ("p90", q(0.9)),
        ("p99", q(0.99)),
        ("p999", q(0.999)),
        ("p9999", q(0.9999)),
        ("max", q(1.0)),
    ]
}

fn print_figures(figures: &[(&str, f64)]) {
    for (name, v) in figures {
        println!("  {name:>6}: {v:8.2} µs");
    }
}

fn print_histogram(samples: &[u32]) {
    println!("  histogram (µs, log2 buckets):");
    let mut buckets = [0usize; 32];
    for &s in samples {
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
}

/// One unit of fixed, data-independent work: a 7×7 matrix product chain (the EKF's kernel).
#[inline(never)]
fn fixed_unit(m: &mut nalgebra::SMatrix<f64, 7, 7>, a: &nalgebra::SMatrix<f64, 7, 7>) {
    *m = (*m * *a) * 0.5 + *a;
}

/// Times `steps` runs of a fixed workload calibrated to a median of `target_us`: its tail is
/// the machine's (interrupts, host stalls), since its work never varies.
fn fixed_work_anchor(target_us: f64, steps: usize) -> Vec<u32> {
    let a = nalgebra::SMatrix::<f64, 7, 7>::from_fn(|i, j| 0.1 / (1.0 + i as f64 + j as f64));
    let mut m = a;
    let time_units = |units: usize, m: &mut nalgebra::SMatrix<f64, 7, 7>| {
        let t0 = Instant::now();
        for _ in 0..units {
            fixed_unit(m, black_box(&a));
        }
        black_box(&*m);
        u32::try_from(t0.elapsed().as_nanos()).unwrap_or(u32::MAX)
    };
    // Calibrate: median time of 100 units over 2000 trials.
    let mut cal: Vec<u32> = (0..2000).map(|_| time_units(100, &mut m)).collect();
    cal.sort_unstable();
    let per_unit_ns = f64::from(cal[cal.len() / 2]).max(1.0) / 100.0;
    let units = ((target_us * 1e3 / per_unit_ns).round() as usize).max(1);
    (0..steps).map(|_| time_units(units, &mut m)).collect()
}

/// Spins on the monotonic clock for `seconds` and counts the gaps between consecutive reads
/// (the core taken away: interrupts, the host descheduling the vCPU), as rates per second of
/// gaps >= 2, 4, ..., 1024 µs (cumulative). This is the machine's share of any tail.
fn interruption_scan(seconds: f64) -> Vec<(u32, f64)> {
    let bounds: [u32; 10] = [2, 4, 8, 16, 32, 64, 128, 256, 512, 1024];
    let mut counts = [0u64; 10];
    let start = Instant::now();
    let mut prev = start;
    loop {
        let now = Instant::now();
        let gap_us = (now - prev).as_nanos() / 1000;
        prev = now;
        for (c, b) in counts.iter_mut().zip(bounds) {
            *c += u64::from(gap_us >= u128::from(b));
        }
        if (now - start).as_secs_f64() >= seconds {
            break;
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    bounds
        .iter()
        .zip(counts)
        .map(|(b, c)| (*b, c as f64 / elapsed))
        .collect()
}
