//! The paper's §IX-D estimation test as the paper ran it: the impedance-controlled arm holds its
//! pose in free space while it is pushed by hand (a `[[push]]` scenario, `task = "hold"`), and
//! the estimated wrench is compared with the pushes' true force.
//!
//! * The estimator's static bias (model error) is measured over the 0.4 s of free space before
//!   the first push and subtracted, as the daemon's tare does before a task.
//! * `wrench_rmse_n`: RMS of |f̂ − f| (force vectors, base frame) over the push windows (each
//!   push's duration plus 0.1 s of release).
//! * `lag_s`: the shift τ ∈ [0, 100 ms] (1 ms steps) minimising the mean |f̂(t) − f(t − τ)|² over
//!   the same windows.

use crate::{ExperimentError, Run, Sample};

/// The release tail added to each push's window, s.
const RELEASE_S: f64 = 0.1;
/// The bias window: this long, ending `BIAS_GAP_S` before the first push, s.
const BIAS_WINDOW_S: f64 = 0.4;
const BIAS_GAP_S: f64 = 0.1;

/// What a push run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct PushMetrics {
    /// Pushes in the scenario.
    pub pushes: usize,
    /// The estimate's bias before the first push (subtracted), N.
    pub bias_n: [f64; 3],
    /// RMS of |f̂ − f| over the push windows, N.
    pub wrench_rmse_n: f64,
    /// RMS per push, N.
    pub rmse_per_push_n: Vec<f64>,
    /// Lag of the estimate behind the true push, s.
    pub lag_s: f64,
    /// The largest true push, N.
    pub peak_true_n: f64,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm2(a: [f64; 3]) -> f64 {
    a.iter().map(|x| x * x).sum()
}

/// Computes [`PushMetrics`] of a hold run on a push scenario.
pub fn push_metrics(run: &Run) -> Result<PushMetrics, ExperimentError> {
    let pushes = run.inputs.scenario()?.pushes;
    let first = pushes
        .iter()
        .map(|p| p.start_s)
        .reduce(f64::min)
        .ok_or_else(|| ExperimentError::Setup(format!("{}: no [[push]]", run.inputs.name)))?;
    let s = &run.samples;
    let in_bias =
        |x: &Sample| (first - BIAS_GAP_S - BIAS_WINDOW_S..first - BIAS_GAP_S).contains(&x.t);
    let bias_samples: Vec<&Sample> = s.iter().filter(|x| in_bias(x)).collect();
    if bias_samples.len() < 100 {
        return Err(ExperimentError::Setup(format!(
            "{}: the first push must start at least {} s into the run",
            run.inputs.name,
            BIAS_GAP_S + BIAS_WINDOW_S
        )));
    }
    let n = bias_samples.len() as f64;
    let mut bias = [0.0; 3];
    for x in &bias_samples {
        for (b, (h, t)) in bias.iter_mut().zip(x.f_hat_xyz.iter().zip(&x.f_true_xyz)) {
            *b += (h - t) / n;
        }
    }
    let est = |x: &Sample| sub(x.f_hat_xyz, bias);
    let window = |i: usize| {
        let p = &pushes[i];
        let t = s.partition_point(|x| x.t < p.start_s);
        let e = s.partition_point(|x| x.t <= p.start_s + p.duration_s + RELEASE_S);
        t..e
    };
    let mut rmse_per_push_n = Vec::with_capacity(pushes.len());
    let (mut se, mut cnt) = (0.0, 0usize);
    for i in 0..pushes.len() {
        let w = window(i);
        let e: f64 = s[w.clone()]
            .iter()
            .map(|x| norm2(sub(est(x), x.f_true_xyz)))
            .sum();
        let len = w.len().max(1);
        rmse_per_push_n.push((e / len as f64).sqrt());
        se += e;
        cnt += w.len();
    }
    let lag_steps = (0..=100usize)
        .map(|k| {
            let mut e = 0.0;
            let mut m = 0usize;
            for i in 0..pushes.len() {
                for j in window(i) {
                    if let Some(lagged) = j.checked_sub(k).and_then(|jk| s.get(jk)) {
                        e += norm2(sub(est(&s[j]), lagged.f_true_xyz));
                        m += 1;
                    }
                }
            }
            (k, e / m.max(1) as f64)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(k, _)| k);
    let peak_true_n = s
        .iter()
        .map(|x| norm2(x.f_true_xyz).sqrt())
        .fold(0.0, f64::max);
    Ok(PushMetrics {
        pushes: pushes.len(),
        bias_n: bias,
        wrench_rmse_n: (se / cnt.max(1) as f64).sqrt(),
        rmse_per_push_n,
        // The samples are one per 1 ms cycle.
        lag_s: lag_steps as f64 * 1e-3,
        peak_true_n,
    })
}
