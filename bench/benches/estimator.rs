//! Estimators (`cargo bench -p osif-bench --bench estimator`): one EKF step (observable form,
//! 21 states; paper form, 28 states), one momentum-observer step, one wrench step (eq. 3 with
//! its singularity guard).
//!
//! Anchor (the iceoryx2 design notes): a dense 28-state EKF predict + update with
//! nalgebra `SMatrix` measures ~18 µs median on this machine and needs ~104 KiB of stack.
//!
//! Before criterion runs, the stack used by one EKF step of each form is measured by stack
//! painting on a fresh thread and printed. The machine is shared, so the dense baseline and a
//! CRBA run in the same session as calibration: compare ratios, not absolute times.

use criterion::{Criterion, criterion_group};
use nalgebra::{Cholesky, SMatrix, SVector};
use osif_control::ekf::{Ekf, EkfConfig, EkfForm, EkfInput};
use osif_control::observer::{MomentumObserver, MomentumObserverConfig};
use osif_control::wrench::{WrenchConfig, WrenchEstimator};
use osif_hal::JointVector;
use osif_hal::model::{ModelConfig, PandaModel};
use std::hint::black_box;

/// The Panda with armature 0.1 and the Franka Hand, as the estimator tests use it.
fn model() -> PandaModel {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.urdf");
    let cfg = ModelConfig {
        tcp_offset: osif_hal::panda::hand_tcp(),
        armature: vec![0.1; 7],
        payload: osif_hal::panda::hand_inertia(),
        ..ModelConfig::default()
    };
    PandaModel::from_urdf_file(urdf, &cfg).expect("panda.urdf loads")
}

fn ready() -> JointVector {
    osif_hal::panda::ready_q()
}

fn input(m: &PandaModel) -> EkfInput {
    let q = ready() + JointVector::from_element(0.01);
    let kin = m.forward_kinematics(&q);
    let jac = m.tcp_jacobian(&kin);
    let mut input = EkfInput::new(
        q,
        JointVector::from_element(1e-3),
        JointVector::from_element(0.5),
        jac,
    );
    input.q_d = ready();
    input
}

fn ekf(form: EkfForm) -> Ekf {
    let cfg = EkfConfig {
        form,
        ..EkfConfig::default()
    };
    Ekf::new(cfg, &ready()).unwrap()
}

fn bench_estimators(c: &mut Criterion) {
    let m = model();
    let inp = input(&m);
    let mut g = c.benchmark_group("estimator");
    for (name, form) in [
        ("ekf step observable (21)", EkfForm::Observable),
        ("ekf step paper (28)", EkfForm::Paper),
    ] {
        let mut f = ekf(form);
        g.bench_function(name, |b| {
            b.iter(|| {
                f.step(black_box(&m), black_box(&inp)).unwrap();
            })
        });
    }
    let mut obs =
        MomentumObserver::new(MomentumObserverConfig::default(), &m, &inp.q, &inp.dq).unwrap();
    g.bench_function("momentum observer step", |b| {
        b.iter(|| {
            obs.step(
                black_box(&m),
                black_box(&inp.q),
                black_box(&inp.dq),
                black_box(&inp.tau_pid),
            )
            .unwrap();
        })
    });
    // Load calibration: the same-machine, same-moment cost of the dense 28-state baseline the
    // note measured at ~18 µs, and of one CRBA (0.38-0.43 µs on an idle core, model bench).
    let mut dense = Dense::new();
    g.bench_function("dense 28-state ekf step (baseline)", |b| {
        b.iter(|| dense.step(black_box(&m), black_box(&inp)))
    });
    g.bench_function("crba (calibration)", |b| {
        b.iter(|| m.mass_matrix(black_box(&inp.q)))
    });
    let mut w = WrenchEstimator::new(WrenchConfig::default()).unwrap();
    g.bench_function("wrench step (eq. 3 + guard)", |b| {
        b.iter(|| {
            w.step(black_box(&inp.jacobian), black_box(&inp.tau_pid))
                .unwrap();
        })
    });
    g.finish();
}

type M28 = SMatrix<f64, 28, 28>;

/// The dense baseline: the paper's 28-state form with full `SMatrix<28, 28>` algebra
/// (`F P F^T + Q`, `K = P H^T S^-1`, `P = (I - K H) P`), as the note's measurement did.
struct Dense {
    x: SVector<f64, 28>,
    p: M28,
    q: M28,
    r: SMatrix<f64, 14, 14>,
    h: SMatrix<f64, 14, 28>,
}

impl Dense {
    fn new() -> Self {
        let mut h = SMatrix::<f64, 14, 28>::zeros();
        for i in 0..14 {
            h[(i, i)] = 1.0;
        }
        let mut r = SMatrix::<f64, 14, 14>::zeros();
        for i in 0..7 {
            r[(i, i)] = 4e-6;
            r[(i + 7, i + 7)] = 4e-10;
        }
        let mut q = M28::zeros();
        for i in 21..28 {
            q[(i, i)] = 1e-2;
        }
        let mut x = SVector::<f64, 28>::zeros();
        x.fixed_rows_mut::<7>(7).copy_from(&ready());
        Self {
            x,
            p: M28::identity() * 1e-3,
            q,
            r,
            h,
        }
    }

    fn step(&mut self, m: &PandaModel, inp: &EkfInput) {
        let cfg = EkfConfig::default();
        let dt = cfg.dt;
        let qh: JointVector = self.x.fixed_rows::<7>(7).into_owned();
        let binv = Cholesky::new(m.mass_matrix(&qh)).unwrap().inverse();
        let g = binv * dt;
        let mut f = M28::identity();
        let kd = SMatrix::<f64, 7, 7>::from_diagonal(&cfg.kd);
        let kp = SMatrix::<f64, 7, 7>::from_diagonal(&cfg.kp);
        let ki = SMatrix::<f64, 7, 7>::from_diagonal(&cfg.ki);
        f.fixed_view_mut::<7, 7>(0, 0)
            .copy_from(&(SMatrix::<f64, 7, 7>::identity() - g * kd));
        f.fixed_view_mut::<7, 7>(0, 7).copy_from(&(-g * kp));
        f.fixed_view_mut::<7, 7>(0, 14).copy_from(&(-g * ki));
        f.fixed_view_mut::<7, 7>(0, 21).copy_from(&g);
        for i in 0..7 {
            f[(7 + i, i)] = dt;
            f[(14 + i, 7 + i)] = dt;
        }
        let mut u = SVector::<f64, 28>::zeros();
        u.fixed_rows_mut::<7>(0)
            .copy_from(&(g * (kd * inp.dq_d + kp * inp.q_d + ki * inp.int_q_d)));
        self.x = f * self.x + u;
        self.p = f * self.p * f.transpose() + self.q;
        let s = self.h * self.p * self.h.transpose() + self.r;
        let k = self.p * self.h.transpose() * Cholesky::new(s).unwrap().inverse();
        let mut y = SVector::<f64, 14>::zeros();
        y.fixed_rows_mut::<7>(0).copy_from(&inp.dq);
        y.fixed_rows_mut::<7>(7).copy_from(&inp.q);
        self.x += k * (y - self.h * self.x);
        self.p = (M28::identity() - k * self.h) * self.p;
        self.p = (self.p + self.p.transpose()) * 0.5;
    }
}

/// Bytes of stack painted below the caller's frame.
const PAINT: usize = 256 * 1024;
const PATTERN: u8 = 0xA5;

/// Paints `PAINT` bytes of this thread's stack below the caller with a pattern and returns the
/// lowest painted address.
#[inline(never)]
fn paint() -> usize {
    let mut buf = std::mem::MaybeUninit::<[u8; PAINT]>::uninit();
    let p = buf.as_mut_ptr().cast::<u8>();
    for i in 0..PAINT {
        // SAFETY: within the local buffer.
        unsafe { std::ptr::write_volatile(p.add(i), PATTERN) };
    }
    black_box(&buf);
    p as usize
}

/// The lowest address above `low` whose pattern was overwritten: the deepest point the stack
/// reached since `paint`.
#[inline(never)]
fn deepest(low: usize) -> usize {
    let p = low as *const u8;
    let mut i = 0;
    // SAFETY: the painted region is this thread's own mapped stack, below the live frames
    // (nothing runs there now); reading a u8 cannot produce an invalid value.
    while i < PAINT && unsafe { std::ptr::read_volatile(p.add(i)) } == PATTERN {
        i += 1;
    }
    low + i
}

/// Stack bytes used by `f` below its caller's frame, measured on a fresh 4 MiB thread.
fn stack_use(f: impl FnOnce() + Send + 'static) -> usize {
    std::thread::Builder::new()
        .stack_size(4 << 20)
        .spawn(move || {
            let marker = 0u8;
            let top = black_box(&marker) as *const u8 as usize;
            let low = paint();
            f();
            top.saturating_sub(deepest(low))
        })
        .unwrap()
        .join()
        .unwrap()
}

fn report_stack() {
    for form in [EkfForm::Observable, EkfForm::Paper] {
        // Model, input and filter are built here and moved in: only the step runs on the
        // painted stack.
        let m = model();
        let inp = input(&m);
        let mut f = ekf(form);
        let used = stack_use(move || {
            f.step(black_box(&m), black_box(&inp)).unwrap();
            black_box(&f);
        });
        println!(
            "stack: one EKF step ({form:?}) uses ~{:.1} KiB",
            used as f64 / 1024.0
        );
    }
    let m = model();
    let inp = input(&m);
    let mut d = Dense::new();
    let used = stack_use(move || {
        d.step(black_box(&m), black_box(&inp));
        black_box(&d);
    });
    println!(
        "stack: one dense 28-state baseline step uses ~{:.1} KiB",
        used as f64 / 1024.0
    );
}

criterion_group!(benches, bench_estimators);

fn main() {
    report_stack();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
