//! The OSIF switch on the task axis (eq. 20): fuzzy α, the impact law (Sec. VI) or the force law
//! (Sec. VII) chosen by α, and the adapted impedance (Sec. VIII), with the runtime rules of
//! osif-spec §4 and the impact → force handoff designed here.
//!
//! ## Axis and signs (a decision: the spec's `f_hat = -f_ext_hat.z` contradicts its own §1)
//! The task axis is z and the approach direction is -z. `f_ext` is the wrench the environment
//! exerts *on the robot*, so a surface pressed from above pushes the robot up: `f_ext.z > 0`.
//! The contact force is therefore `f̂ = +f_ext_hat.z` (>= 0 when pressing, as the golden file's
//! `f = -K_e x` with `x < 0` in the surface), which is what the simulator's ground truth gives.
//! The laws act on the compliant reference of the admittance (`z`, `ż` of `x_c`, eqs. 1-2): it
//! is the plant the LQR and SDRE are designed for (`M ẍ + D (ẋ - ẋ_d) + K (x - x_d) = f`), it
//! is noise-free, and the inner loops make the robot follow it.
//!
//! ## Runtime rules (spec §4)
//! 1. Integrators are never reset at a switch: the impact integrals (`t_imp`, `∫f̂_imp`)
//!    advance only in impact mode, the force integral only in force mode; [`OsifAxis::start`]
//!    resets all.
//! 2. Force mode is left only when `α <= α_min - hysteresis` (0.02) and, with
//!    [`Handoff::Bumpless`], the estimate is below the exit band (see below).
//! 3. Impact mode: `x_d = x`, `ẋ_d = u_impact`; force mode: `x_d = x + u_force`, `ẋ_d = 0`.
//! 4. Below `K_t = kt_floor` (1 N/m) the SDRE is not called.
//! 5. The impact gains use D_min only and are designed once ([`OsifAxis::new`]).
//! 6. (Ours) Force mode, once entered, is kept for at least `min_force_dwell_s` (50 ms): the
//!    sensorless estimate's ~0.35 N RMS noise is larger than the 0.02 hysteresis (~0.2 N at
//!    α_min), and without a debounce the first contact chatters (9 switches measured on the
//!    simulated Panda, 3 with it).
//! 7. (Ours, Bumpless) **Exit band sized from the estimate's noise.** Force mode is left only
//!    when also `|f̂| <= 4 σ̂` (within `[0.2, 0.5] f_switch`; until the fast approach it was
//!    `f_switch - 4 σ̂`: see [`OsifAxis::exit_force`]), σ̂ the standard deviation
//!    of f̂ measured over the first second of the task's first approach (free space, after the
//!    tare; Welford, shrunk towards a 0.5 N prior while few samples are in), the band capped at
//!    `f_switch / 2` so a lost contact (f̂ → 0) always leaves force mode. Why: after the switch
//!    the force rises through the switching band at only ~10-20 N/s (K_t starts at ~0), so it
//!    lingers ~0.2 s near f_switch; the 0.02 hysteresis is ~0.2 N there, the EKF's noise
//!    0.37 N RMS: 3 switches per contact on every shipped scenario. 4 σ makes a false exit a
//!    < 1e-3 event per contact (the constants' docs), and sizing it from the measured noise
//!    keeps it right for another estimator (observer 0.5 N, joint torque sensors ~0.1 N) or
//!    sensor noise. The α-only rule of the spec cannot express this: α is flat at its
//!    floor (0.186) below f_l2 = 4 N. The entry (α > α_min, eq. 20) is unchanged, so the
//!    detection delay is too.
//! 8. (Ours) Over the impact transient (150 ms after an entry), force mode is left only once
//!    the exit conditions (rules 2 and 7) have held for `min_contact_loss_s` (40 ms): with the
//!    fast approach the arm rebounds off a stiff surface for 10-20 ms after the impact
//!    (restitution), which is not a lost contact (3 switches per probe at 30-50 kN/m without
//!    it, `docs/approach-model.md`). Later a loss must hold for only `LOSS_CONFIRM_S` (10 ms,
//!    about the EKF's noise correlation time), so the push is released before the arm lunges
//!    into the gap, but a single noisy sample of a contact that is still there does not end
//!    it: on the worst plant of the sweep (encoder noise ×2, σ̂ ≈ 0.6 N, the band capped at
//!    2.46 N) one sample of a 3-4 N contact dipped below the band and the probe switched 3
//!    times (17 of 288 sweep cases with rule 9; none with the 10 ms).
//! 9. (Ours, Bumpless) **The force law's impedance is scheduled on α at the reference.** In
//!    force mode K_t and D_t (eqs. 52-53) are taken at `α(f_ref)`, the operating point the
//!    force law regulates to, instead of `α(f̂)`; impact mode keeps `α(f̂)` (eq. 20 and the
//!    switch itself are unchanged, and so is the reported α). Why, measured on the sweep's
//!    impact-dominated runs (f_ref 6 and 8 N: in the middle of eq. 52's ramp, which goes from
//!    K_min at f_switch = 4.92 N to K_max at ~10 N):
//!    * `α(f̂)` is at its floor, so K_t = K_min = 0, whenever the estimate is below f_switch,
//!      and after the rebound of a stiff impact the force settles there (true 4.07 N on
//!      50 kN/m, push 4.07 N): the SDRE is below its floor (rule 4), the push is held, the
//!      force integral is frozen, and the probe stays at 4 N in force mode until it times out
//!      (26 135 fallbacks). The paper's schedule assumes force mode ⇔ f̂ > f_switch, which
//!      rules 6-8 (kept for the switching's sake) do not give.
//!    * In the velocity form (below) the increments are taken at this cycle's gains, so a
//!      gain that follows the estimate's noise rectifies it: K_t is high when f̂ is high, i.e.
//!      when the position term's increment `K_t G2 Δx` (x = -f̂/K_e) is negative, and low
//!      when it is positive. On the worst plant (f̂ noise ~0.6 N) the push fell from 6.9 N to
//!      4.4 N in 0.7 s with the true force at 5 N < f_ref, until a dip left force mode: 69
//!      switches and a timeout. A gain-scheduled law is scheduled on a slowly varying
//!      variable, not on its own noisy output.
//!
//!    With f_ref 30 N `α(f_ref)` is 1: K_max and D_max from the switch (they were reached at
//!    ~10 N before); the shipped probes' overshoot and error moved by ≤ 0.2 % and ≤ 0.01 N.
//! 10. (Ours, Bumpless) **Anti-windup against a lost contact.** The push is not raised while
//!     the exit conditions hold (α ≤ α_min − hysteresis and `|f̂|` within the exit band: the
//!     estimate reads zero force), nor while the force is below the switching force and the
//!     compliant reference travels into the surface faster than the free-space approach speed
//!     (travel without force: nothing resists, the part slides). A sliding part then does not
//!     wind the integral up while rules 6-8 confirm the loss, whereas a force that sags while
//!     the position stays keeps the integral gain of rule 9 and is restored. With `α(f̂)` the
//!     same freeze came from K_t → 0, which also froze the sagging force. In assembly trial 2
//!     the estimate reads ~2 N (above the 1.5 N band) for 25 ms while the part falls at 20-46
//!     mm/s after the chamfer: the travel criterion holds the push at 44.0 N from 6 ms after
//!     the slide (it rose to 45.5 N without it).
//!
//! ## The impact → force handoff ([`Handoff`])
//! With the paper's laws alone ([`Handoff::Paper`]) the only push in impact mode once the surface
//! stops the robot is the impact integral winding up, and right after the switch the force law
//! pushes with `K_t u` where `K_t ≈ 0` (α is just above α_min): the force collapses, the loop
//! chatters across α_min and each re-entry releases the wound-up impact integral (spec §4).
//! [`Handoff::Bumpless`] (the default) is standard bumpless transfer for a gain-scheduled
//! switching controller:
//! * **Bounded blocked push.** The impact set-point is limited to
//!   `|ẋ_d| <= (f_switch + margin) / D_min` (f_switch: the force at which α crosses α_min, 4.92 N
//!   with the defaults; margin 2 N), with conditional integration (the reference integral stops
//!   while saturated): once blocked, the robot presses with at most ~6.9 N whatever the surface
//!   stiffness, enough to cross the switch with a margin for estimate noise. Free-space approach
//!   is unaffected (`|v_ref| D_min` = 0.8-1.7 N).
//! * **Push carried across the switch.** Eq. (39) is run in velocity (incremental) form: the
//!   state is the commanded push `P = -K_t u = K_t (G1 ẋ + G2 x) + K_t G3 ∫(f_ref - f̂)`,
//!   advanced each cycle by its increment at this cycle's gains,
//!   `ΔP = K_t (G1 Δẋ + G2 Δx) + dt K_t G3 (f_ref - f̂)`. For constant gains it is exactly the
//!   SDRE law; when K_t and the SDRE gains move with α (K_t goes from ~0 to K_max between 4.9
//!   and 10 N) nothing jumps, which is the usual bumpless form of a gain-scheduled controller.
//!   At each entry into force mode `P` starts at the impact law's last push. The set-point is
//!   `x_d = x - P / K_t`; below the K_t floor the SDRE is not called (rule 4) and `P` is held
//!   through a stiffness equal to the floor. Anti-windup keeps `P` in `[0, 2 f_ref]`: the law
//!   never pulls on the surface and never pushes more than twice the reference.
//! * **The deformation x once f_ref is reached** (2-DOF in effect: the position term shapes the
//!   rise, the integral alone sets the steady state). On the Panda the robot follows the
//!   compliant reference through the inner loop's finite stiffness (~4.8 kN/m on z at the ready
//!   pose: 7 mm behind it at 33 N) and catches up only slowly (K_pc = 0.25 1/s, eq. 4, and
//!   the joint integrators): for seconds the reference keeps rising while the force stays. The
//!   SDRE's `K_t G2 x` (x = reference − latched surface) reads that as a deformation and
//!   pushes against it; the integral balances it only with a steady error `(G2/G3) ẋ`
//!   (1087 s·N/m × ~1 mm/s: the 0.85-1.5 N measured, creeping up through the hold). So from the
//!   first cycle the force has reached f_ref in each contact, x is the force model's own
//!   deformation `x = -f̂/K_e` (eq. 40; offset so it is continuous, through a 20 ms
//!   complementary filter that keeps the reference's x above 50 rad/s and only removes noise).
//!   "Reached" is the estimate through a 10 ms filter (`REACHED_FILTER_S`): on the first raw
//!   sample at f_ref the true force was still 2 N short at twice the encoder noise (28.0 N, f̂
//!   0.7 N RMS), the position term's damping went early and the force overshot to 31.3 N
//!   (20 ms mean; 30.6 N with the filter: overshoot ≤ 5 % in 71/72 of the sweep's worst-plant
//!   tracking runs, 68/72 before; the one left was a 0.6 N spike of the true force's jitter on
//!   a 3 % overshoot, gone since the PID damps with the EKF's q̇, `joint::VelocityFeedback`).
//!   Before that, while the force rises, the reference's travel *is* the deformation (environment plus inner
//!   loop) and its position feedback is what damps the rise (ζ ≈ 1 for series stiffnesses of
//!   2.5-4.4 kN/m; the force-model x alone would give ζ ≈ 0.45 there and ~20 % overshoot).
//!   Measured on the simulated Panda: steady-state error 0.09-0.19 N and overshoot 1.9-3.4 %
//!   with it, 0.85-1.5 N and 4.2-6.3 % without.
//! * Optionally the force reference is ramped from the switch ([`SdreParams::force_ramp_rate`],
//!   off by default: on stiff surfaces a ramp lets the force sag back across α_min).
//!
//! Measured on the 1-DoF plant of spec §4 (`control/tests/osif_axis.rs`: surface 1 cm below,
//! K_e 5-50 kN/m, 10 and 20 N limits, f_ref 30 N, 5 ms estimate lag): Paper switches 3-7 times,
//! Bumpless once; both land at 30.000 N; Bumpless overshoots by 0-1.0 N (≤ 3.4 %) and settles
//! in 0.20-0.99 s (Paper 0.27-1.29 s); the force before the first switch is the same for both
//! (5.0-6.1 N, under either limit). On the same test's Panda-like plant (inner-loop lag and
//! creep, 0.37 N estimate noise): one switch, ≤ 0.08 N steady-state error, ≤ 4.1 % overshoot
//! (without the two measures above: 1.02 N and 5 switches).
//!
//! ## Surface latch
//! `z_c = z + f̂ / K_e` (spec §1) is latched at each entry into force mode (a decision; the
//! spec latches at the first switch only, which is the same for a probe, but in an assembly the
//! part slides past the chamfer and meets a new surface: a stale `z_c` would make the SDRE's
//! model force `-K_e x` hundreds of newtons). [`SurfaceLatch::First`] keeps the spec's literal
//! rule.

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::adapt::{AdaptError, AdaptParams, Mode, ModeSwitch};
use crate::force::{Sdre, SdreError, SdreInput, SdreParams, Unsolvable};
pub use crate::fuzzy::FuzzyInputs;
use crate::fuzzy::{BuildError, CentroidMemo, Engine, EvalError, SwitchingParams};
pub use crate::impact::ImpactLaw;
use crate::impact::{ImpactError, ImpactLqr, ImpactParams};
use crate::param::ParamError;
use nalgebra::Vector2;
use serde::Deserialize;

/// Bumpless force law, once the force has reached f_ref: time constant of the complementary
/// estimate of the deformation x (the compliant reference above 1/τ, the force model
/// `x = -f̂/K_e` of eq. 40 below), s. 20 ms puts the crossover at 50 rad/s, above the force
/// loop's closed-loop poles (2.5-25 rad/s for K_e 5-50 kN/m on the Panda), so it only filters
/// the estimate's noise out of the position term.
const DEFORMATION_FILTER_S: f64 = 0.02;

/// Bumpless force law: time constant of the estimate that decides when the force has reached
/// f_ref (the position term then uses the force model's deformation), s: the EKF's noise
/// correlation time (~10 ms, as `LOSS_CONFIRM_S`), so that one noisy sample is not the force,
/// with a lag of 10 ms × the force's rate. (20 ms, the deformation filter's, gave the same on
/// the sweep but 5.003 % overshoot on the noise-free 1-DoF plant of `control/tests/osif_axis.rs`
/// at 30 kN/m, where the force rises fastest.)
const REACHED_FILTER_S: f64 = 0.01;

/// The bounded blocked push (Bumpless) lets the impact law command up to this multiple of the
/// approach speed: the u_pi law overshoots v_ref by a few per cent while it accelerates the
/// reference, and clipping there would slow the approach.
pub const APPROACH_HEADROOM: f64 = 1.25;

/// Rule 8 applies this long after an entry into force mode, s: the impact and its rebound
/// (a 10-20 ms flight after 10-15 ms of contact on 30-50 kN/m surfaces, measured) are over by
/// then.
const IMPACT_TRANSIENT_S: f64 = 0.15;

/// After the impact transient, the exit conditions must hold this long before force mode is
/// left (rule 8), s: about the EKF's noise correlation time (~10 ms), so that one noisy sample
/// of a contact still there is not a loss, while the push of a contact really lost is released
/// within 10 ms (0.3 mm of travel at the 30 mm/s a sliding part reaches in assembly trial 2).
const LOSS_CONFIRM_S: f64 = 0.01;

/// Exit band of force mode in standard deviations of the force estimate's free-space noise
/// (Bumpless): a Gaussian estimate dips 4 σ below its mean with probability 3e-5 per
/// independent sample, i.e. < 1e-3 over the ~20 independent samples (EKF correlation ~10 ms)
/// of the ~0.2 s the force needs to rise clear of the switching force.
const EXIT_BAND_SIGMAS: f64 = 4.0;
/// The exit force never exceeds this fraction of the switching force, so a real loss of
/// contact (the force falls to ~0) always leaves force mode, and is never below
/// `EXIT_MIN_FRAC` of it (an estimator with almost no noise still needs a margin for bias).
const EXIT_BAND_MAX_FRAC: f64 = 0.5;
const EXIT_MIN_FRAC: f64 = 0.2;
/// Samples of the first approach (impact mode, free space) the noise is measured over (1 s).
const NOISE_WINDOW: u32 = 1000;
/// Prior of the noise estimate, N, weighted as `NOISE_PRIOR_SAMPLES` samples: the momentum
/// observer's measured free-space noise (0.51 N, the noisiest shipped estimator), for a contact
/// that comes before the window has filled.
const NOISE_PRIOR_N: f64 = 0.5;
const NOISE_PRIOR_SAMPLES: f64 = 50.0;

/// The impact → force handoff (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Handoff {
    /// Bounded blocked push and the push carried across the switch (the default).
    #[default]
    Bumpless,
    /// The paper's laws with the runtime rules only.
    Paper,
}

/// When the surface position `z_c` is latched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum SurfaceLatch {
    /// At every entry into force mode (the default).
    #[default]
    EveryContact,
    /// At the first switch of a task only (the spec's literal rule).
    First,
}

/// Configuration of the task-axis controller: the four tables of the config's
/// `[controller]` it runs. `Default` is the spec's (§4, §7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OsifConfig {
    /// Impact design and law (its `d` must equal `adapt.d_min`, its `m` the SDRE's `m`).
    pub impact: ImpactParams,
    /// Force design (`f_ref` here is the default reference; tasks set their own) and the
    /// handoff.
    pub sdre: SdreParams,
    pub adapt: AdaptParams,
    /// Fuzzy α and the mode switch's hysteresis and dwell.
    pub switching: SwitchingParams,
    /// Control period, s.
    pub dt: f64,
}

impl Default for OsifConfig {
    fn default() -> Self {
        Self {
            impact: ImpactParams::default(),
            sdre: SdreParams::default(),
            adapt: AdaptParams::default(),
            switching: SwitchingParams::default(),
            dt: 1e-3,
        }
    }
}

/// Why an [`OsifConfig`] was refused (setup).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OsifConfigError {
    #[error("impact: {0}")]
    Impact(#[from] ImpactError),
    #[error("force: {0}")]
    Sdre(#[from] SdreError),
    #[error("adaptation: {0}")]
    Adapt(#[from] AdaptError),
    #[error("fuzzy: {0}")]
    Fuzzy(#[from] BuildError),
    /// A parameter of the adaptation or the switching is out of range (its field named in
    /// its table, `adapt` or `switching`).
    #[error("{0}")]
    Param(ParamError),
    /// The impact gains must be designed for D_min (rule 5) and one impedance mass.
    #[error("Inconsistent: {0}")]
    Inconsistent(&'static str),
    /// A scalar parameter is out of range.
    #[error("OutOfRange: `{0}`")]
    OutOfRange(&'static str),
    /// α never exceeds α_min on the force range: force mode could never be entered.
    #[error("NoSwitch: α never exceeds α_min on the fuzzy force range")]
    NoSwitch,
}

/// Why a task-axis step or set-point was refused (state unchanged).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum OsifStepError {
    #[error("NonFinite: the `{0}` input is not finite")]
    NonFinite(&'static str),
    #[error("fuzzy: {0}")]
    Fuzzy(EvalError),
    /// A task reference is not finite or not positive.
    #[error("BadReference: `{0}` must be finite and > 0")]
    BadReference(&'static str),
}

/// One cycle's inputs on the task axis.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisInput {
    /// Contact force along the surface normal, tared, N (>= 0 pressing).
    pub f_hat: f64,
    /// Compliant reference z, m (base frame).
    pub z: f64,
    /// Compliant reference ż, m/s.
    pub zdot: f64,
}

/// One cycle's outputs on the task axis (the impedance target of eqs. 1-2 on z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisOutput {
    pub alpha: f64,
    pub mode: Mode,
    /// Adapted stiffness handed to the impedance, N/m (eq. 52 corrected).
    pub k_t: f64,
    /// Adapted damping, N s/m (eq. 53 corrected).
    pub d_t: f64,
    /// Target position z_d, m.
    pub z_d: f64,
    /// Target velocity ż_d, m/s.
    pub zdot_d: f64,
    /// The active law's output (impact: a velocity, m/s; force: an offset, m).
    pub u: f64,
    /// Eq. (30) for the current impact limit, m/s (< 0).
    pub v_ref: f64,
    /// Latched surface z_c, m (NaN before the first contact).
    pub z_c: f64,
    /// The commanded push on the reference, N (>= 0 pressing): `-D ẋ_d - K (x_d - x)`.
    pub push: f64,
    /// Force integral in newtons (Bumpless) or `G3 ∫e` scaled by K_t (Paper).
    pub force_integral: f64,
    /// The SDRE was solved this cycle (false in impact mode and on a fallback).
    pub sdre_solved: bool,
    /// Why the SDRE fell back this cycle.
    pub sdre_fallback: Option<Unsolvable>,
    /// The impact set-point was saturated (Bumpless).
    pub impact_saturated: bool,
    /// The mode changed this cycle.
    pub switched: bool,
}

/// Counters since [`OsifAxis::start`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AxisCounters {
    pub steps: u64,
    pub phase_switches: u32,
    /// SDRE fallbacks (unsolvable or below the K_t floor in force mode).
    pub sdre_fallbacks: u64,
}

/// The task-axis controller (built at setup; `step` is RT-safe).
#[derive(Debug, Clone)]
pub struct OsifAxis {
    cfg: OsifConfig,
    engine: Engine,
    /// The last α defuzzification (see [`Engine::evaluate1_memo`]).
    alpha_memo: CentroidMemo,
    /// The last defuzzification of α at the force reference (rule 9).
    sched_memo: CentroidMemo,
    impact: ImpactLqr,
    sdre: Sdre,
    switch: ModeSwitch,
    f_switch: f64,
    f_ref_imp: f64,
    f_ref: f64,
    v_ref: f64,
    /// Rate of the impact law's force-integral reference, N (`η_ref[1] = rate · t`): f_ref_imp
    /// with eq. (30)'s speed, else the modelled impact force of the approach speed in use,
    /// `c |v_ref|` (eq. 29), so the two references of the LQR agree.
    int_ref_rate: f64,
    /// Approach speed chosen by the controller (m/s, > 0), instead of eq. (30)'s.
    approach_speed: Option<f64>,
    // Impact integrals (rule 1).
    t_imp: f64,
    int_f_imp: f64,
    // Force integrals (rule 1): Paper uses ∫f̂ and ∫f_ref, Bumpless the push I_F.
    int_f_hat: f64,
    int_f_ref: f64,
    push_integral: f64,
    /// Low-frequency mismatch between the reference deformation and the force model's, m.
    x_bias: f64,
    /// The mismatch when the force first reached f_ref in this contact (NaN before).
    x_bias0: f64,
    /// The estimate through `REACHED_FILTER_S` in force mode, for "f_ref reached", N.
    f_reached: f64,
    /// Welford statistics of f̂ over the first approach: count, mean, sum of squares.
    noise_n: u32,
    noise_mean: f64,
    noise_m2: f64,
    f_shaped: f64,
    t_force: f64,
    /// How long the exit conditions have held in force mode, s (rule 8).
    t_loss: f64,
    prev_x: f64,
    prev_zdot: f64,
    z_c: f64,
    latched: bool,
    last_push: f64,
    /// This cycle the exit conditions hold in force mode: the estimate reads a lost contact
    /// (rule 10).
    contact_lost: bool,
    counters: AxisCounters,
}

impl OsifAxis {
    /// Validates the configuration, builds the fuzzy engine and designs the impact gains once
    /// (setup, allocates). The task references start at 10 N impact limit and `cfg.sdre.f_ref`.
    pub fn new(cfg: OsifConfig) -> Result<Self, OsifConfigError> {
        cfg.adapt
            .validate()
            .map_err(|e| OsifConfigError::Param(e.in_table("adapt")))?;
        cfg.switching
            .validate()
            .map_err(|e| OsifConfigError::Param(e.in_table("switching")))?;
        if (cfg.impact.d - cfg.adapt.d_min).abs() > 1e-12 * cfg.adapt.d_min.max(1.0) {
            return Err(OsifConfigError::Inconsistent(
                "impact.d must equal adapt.d_min",
            ));
        }
        if (cfg.impact.m - cfg.sdre.m).abs() > 1e-12 * cfg.sdre.m.max(1.0) {
            return Err(OsifConfigError::Inconsistent("impact.m must equal sdre.m"));
        }
        if !(cfg.dt.is_finite() && cfg.dt > 0.0 && cfg.dt <= 0.1) {
            return Err(OsifConfigError::OutOfRange("dt"));
        }
        let impact = ImpactLqr::new(&cfg.impact)?;
        let sdre = Sdre::new(cfg.sdre)?;
        let engine = match cfg.switching.fuzzy_inputs {
            FuzzyInputs::ForceOnly => Engine::osif_force_only(&cfg.switching)?,
            FuzzyInputs::ForceAndVelocity => Engine::osif_two_input(&cfg.switching)?,
        };
        let switch = ModeSwitch::new(cfg.adapt.alpha_min, cfg.switching.hysteresis)?;
        let f_switch = switching_force(
            &engine,
            cfg.switching.fuzzy_inputs,
            &cfg.switching,
            cfg.adapt,
        )
        .ok_or(OsifConfigError::NoSwitch)?;
        let mut axis = Self {
            cfg,
            engine,
            alpha_memo: CentroidMemo::default(),
            sched_memo: CentroidMemo::default(),
            impact,
            sdre,
            switch,
            f_switch,
            f_ref_imp: 10.0,
            f_ref: cfg.sdre.f_ref,
            v_ref: 0.0,
            int_ref_rate: 10.0,
            approach_speed: None,
            t_imp: 0.0,
            int_f_imp: 0.0,
            int_f_hat: 0.0,
            int_f_ref: 0.0,
            push_integral: 0.0,
            x_bias: 0.0,
            x_bias0: f64::NAN,
            f_reached: 0.0,
            noise_n: 0,
            noise_mean: 0.0,
            noise_m2: 0.0,
            f_shaped: 0.0,
            t_force: 0.0,
            t_loss: 0.0,
            prev_x: 0.0,
            prev_zdot: 0.0,
            z_c: f64::NAN,
            latched: false,
            last_push: 0.0,
            contact_lost: false,
            counters: AxisCounters::default(),
        };
        axis.start(10.0, cfg.sdre.f_ref)
            .map_err(|_| OsifConfigError::OutOfRange("sdre.f_ref"))?;
        Ok(axis)
    }

    /// The configuration.
    pub fn config(&self) -> &OsifConfig {
        &self.cfg
    }

    /// The force at which α first exceeds α_min (4.9157 N with the defaults), N.
    pub fn switching_force(&self) -> f64 {
        self.f_switch
    }

    /// The free-space standard deviation of the force estimate measured over the first
    /// approach (shrunk towards a 0.5 N prior while few samples are in), N.
    pub fn noise_sigma(&self) -> f64 {
        let n = f64::from(self.noise_n.saturating_sub(1));
        let var = (self.noise_m2 + NOISE_PRIOR_SAMPLES * NOISE_PRIOR_N * NOISE_PRIOR_N)
            / (n + NOISE_PRIOR_SAMPLES);
        var.max(0.0).sqrt()
    }

    /// Force mode is left only when `|f̂|` is at or below this (and α at or below
    /// α_min - hysteresis, rule 2): `4 σ̂`, within `[0.2, 0.5] f_switch` (Bumpless), N.
    pub fn exit_force(&self) -> f64 {
        // Contact is lost when the estimate is back within its free-space noise: 4 σ̂ above
        // zero, not 4 σ̂ below the switching force. A fast approach's impact crosses the
        // switching force for ~10 ms and the rebound then leaves the force at the impact
        // law's push (~3 N), in contact but below the old band: 3 switches per probe on
        // 30-50 kN/m surfaces (`docs/approach-model.md`).
        (EXIT_BAND_SIGMAS * self.noise_sigma()).clamp(
            EXIT_MIN_FRAC * self.f_switch,
            EXIT_BAND_MAX_FRAC * self.f_switch,
        )
    }

    /// The impact limit and the force reference in use, N.
    pub fn references(&self) -> (f64, f64) {
        (self.f_ref_imp, self.f_ref)
    }

    /// Counters since the last start.
    pub fn counters(&self) -> &AxisCounters {
        &self.counters
    }

    /// Task start: impact mode, every integrator reset (rule 1), the new references.
    /// RT-safe; on a bad reference nothing changes.
    pub fn start(&mut self, f_ref_imp: f64, f_ref: f64) -> Result<(), OsifStepError> {
        self.set_references(f_ref_imp, f_ref)?;
        self.switch.reset();
        self.t_imp = 0.0;
        self.int_f_imp = 0.0;
        self.int_f_hat = 0.0;
        self.int_f_ref = 0.0;
        self.push_integral = 0.0;
        self.x_bias = 0.0;
        self.x_bias0 = f64::NAN;
        self.f_reached = 0.0;
        self.noise_n = 0;
        self.noise_mean = 0.0;
        self.noise_m2 = 0.0;
        self.f_shaped = 0.0;
        self.t_force = 0.0;
        self.t_loss = 0.0;
        self.z_c = f64::NAN;
        self.latched = false;
        self.last_push = 0.0;
        self.contact_lost = false;
        self.counters = AxisCounters::default();
        Ok(())
    }

    /// Live set-point update (the integrators are kept). RT-safe; on a bad reference nothing
    /// changes.
    pub fn set_references(&mut self, f_ref_imp: f64, f_ref: f64) -> Result<(), OsifStepError> {
        if !(f_ref_imp.is_finite() && f_ref_imp > 0.0) {
            return Err(OsifStepError::BadReference("f_ref_imp"));
        }
        if !(f_ref.is_finite() && f_ref > 0.0) {
            return Err(OsifStepError::BadReference("f_ref"));
        }
        let sdre = Sdre::new(SdreParams {
            f_ref,
            ..self.cfg.sdre
        })
        .map_err(|_| OsifStepError::BadReference("f_ref"))?;
        self.sdre = sdre;
        self.f_ref_imp = f_ref_imp;
        self.f_ref = f_ref;
        self.update_v_ref();
        Ok(())
    }

    /// Sets the approach speed (m/s, > 0) the impact law tracks instead of eq. (30)'s, or
    /// `None` for eq. (30). Kept across [`OsifAxis::start`] and [`OsifAxis::set_references`]
    /// (the controller recomputes it when the limit changes). RT-safe; a speed that is not
    /// finite and positive is refused and nothing changes.
    pub fn set_approach_speed(&mut self, speed: Option<f64>) -> Result<(), OsifStepError> {
        if let Some(v) = speed
            && !(v.is_finite() && v > 0.0)
        {
            return Err(OsifStepError::BadReference("approach_speed"));
        }
        self.approach_speed = speed;
        self.update_v_ref();
        Ok(())
    }

    /// The approach speed in use, m/s (> 0).
    pub fn approach_speed(&self) -> f64 {
        -self.v_ref
    }

    fn update_v_ref(&mut self) {
        match self.approach_speed {
            Some(v) => {
                self.v_ref = -v;
                // Eq. (29): the impact force the model assigns to this speed.
                self.int_ref_rate = self.impact.c * v;
            }
            None => {
                // Eq. (30).
                self.v_ref = self.impact.v_ref(self.f_ref_imp);
                self.int_ref_rate = self.f_ref_imp;
            }
        }
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.switch.mode()
    }

    /// One cycle: α (eq. 21), the mode (eq. 20 with hysteresis), the active law and the adapted
    /// impedance (eqs. 52-53). RT-safe: no allocation, no panic, bounded work. A non-finite
    /// input is refused and the state is left unchanged.
    pub fn step(&mut self, input: &AxisInput) -> Result<AxisOutput, OsifStepError> {
        for (name, v) in [("f_hat", input.f_hat), ("z", input.z), ("zdot", input.zdot)] {
            if !v.is_finite() {
                return Err(OsifStepError::NonFinite(name));
            }
        }
        let f = input.f_hat;
        // Eq. (21) (force only) or eq. (19) (force and velocity): α from |f̂| (and |ẋ|).
        let alpha = match self.cfg.switching.fuzzy_inputs {
            // Memoised centroid: bit-identical to `evaluate1`, skips the 100-sample centroid
            // (~6000 instructions, 8 % of the step) while α is on a plateau.
            FuzzyInputs::ForceOnly => self.engine.evaluate1_memo(&[f.abs()], &mut self.alpha_memo),
            FuzzyInputs::ForceAndVelocity => self
                .engine
                .evaluate1_memo(&[f.abs(), input.zdot.abs()], &mut self.alpha_memo),
        }
        .map_err(OsifStepError::Fuzzy)?;
        let before = self.switch.mode();
        if before == Mode::Impact
            && self.counters.phase_switches == 0
            && self.noise_n < NOISE_WINDOW
        {
            // Free-space noise of the estimate, over the first approach (Welford).
            self.noise_n += 1;
            let d = f - self.noise_mean;
            self.noise_mean += d / f64::from(self.noise_n);
            self.noise_m2 += d * (f - self.noise_mean);
        }
        let dwelling = before == Mode::Force && self.t_force < self.cfg.switching.min_force_dwell_s;
        // Bumpless: force mode is left only below the noise-sized exit band as well.
        let in_band = self.cfg.sdre.handoff == Handoff::Bumpless
            && before == Mode::Force
            && f.abs() > self.exit_force();
        // Rule 8 (ours): the exit conditions must hold for `min_contact_loss_s` before force mode
        // is left, so that the rebound of a fast impact (the arm leaves a stiff surface for
        // ~10-20 ms, the estimate lags it) is not a lost contact. After the impact transient
        // (`IMPACT_TRANSIENT_S` after the entry) for `LOSS_CONFIRM_S` only: a contact lost then
        // (the surface gave way, the part slid off a chamfer) must release the push quickly,
        // or the arm lunges into the gap, but one noisy sample is no loss.
        let lost = before == Mode::Force
            && !in_band
            && alpha <= self.cfg.adapt.alpha_min - self.cfg.switching.hysteresis;
        // Rule 10: the force law does not raise the push while the estimate reads zero force,
        // nor while the reference travels into the surface at the free-space approach speed
        // with the force below the switching force (the part slides: travel without force).
        let sliding =
            before == Mode::Force && f.abs() < self.f_switch && input.zdot < self.v_ref.min(0.0);
        self.contact_lost = lost || sliding;
        let exit_wanted = lost && !dwelling;
        self.t_loss = if exit_wanted {
            self.t_loss + self.cfg.dt
        } else {
            0.0
        };
        let confirm = if self.t_force < IMPACT_TRANSIENT_S {
            self.cfg.switching.min_contact_loss_s
        } else {
            LOSS_CONFIRM_S
        };
        let debouncing = exit_wanted && self.t_loss < confirm;
        let mode = if self.cfg.switching.impact_only {
            Mode::Impact
        } else if dwelling || in_band || debouncing {
            // Debounce: force mode is kept for `min_force_dwell_s` after entering it, while
            // the force is above the exit band, and until a loss of contact has lasted.
            Mode::Force
        } else {
            self.switch.update(alpha)
        };
        self.t_force = if mode == Mode::Force && before == Mode::Force {
            self.t_force + self.cfg.dt
        } else {
            0.0
        };
        let switched = mode != before;
        if switched {
            self.counters.phase_switches = self.counters.phase_switches.saturating_add(1);
        }
        self.counters.steps = self.counters.steps.saturating_add(1);
        // Rule 9: in force mode (Bumpless) the impedance of eqs. 52-53 is taken at α(f_ref),
        // the force law's operating point, not at the noisy α(f̂).
        let imp = if mode == Mode::Force && self.cfg.sdre.handoff == Handoff::Bumpless {
            let a = match self.cfg.switching.fuzzy_inputs {
                FuzzyInputs::ForceOnly => self
                    .engine
                    .evaluate1_memo(&[self.f_ref], &mut self.sched_memo),
                FuzzyInputs::ForceAndVelocity => self
                    .engine
                    .evaluate1_memo(&[self.f_ref, input.zdot.abs()], &mut self.sched_memo),
            }
            .map_err(OsifStepError::Fuzzy)?;
            self.cfg.adapt.impedance(a)
        } else {
            self.cfg.adapt.impedance(alpha)
        };
        let dt = self.cfg.dt;
        let out = match mode {
            Mode::Impact => self.impact_step(input, alpha, imp.d_t.max(self.cfg.adapt.d_min), dt),
            Mode::Force => {
                if switched
                    && (!self.latched || self.cfg.sdre.surface_latch == SurfaceLatch::EveryContact)
                {
                    // Spec §1: the undeformed surface from the force model f = -K_e x.
                    self.z_c = input.z + f / self.cfg.sdre.k_e;
                    self.latched = true;
                }
                self.force_step(input, alpha, imp.k_t, imp.d_t, switched, dt)
            }
        };
        let out = AxisOutput { switched, ..out };
        self.last_push = out.push;
        Ok(out)
    }

    /// The most the impact law pushes a blocked reference with (Bumpless), N: the switching
    /// force plus the handoff margin, or the approach speed's push with headroom when that is
    /// more.
    fn blocked_push_max(&self) -> f64 {
        (self.f_switch + self.cfg.sdre.handoff_margin_n)
            .max(APPROACH_HEADROOM * -self.v_ref * self.cfg.adapt.d_min)
    }

    fn impact_step(&mut self, input: &AxisInput, alpha: f64, d_t: f64, dt: f64) -> AxisOutput {
        let c = self.impact.c;
        // Rule 1: the impact integrals advance only here. ∫f̂ = ∫(-c ż) dt (eq. 29 modelled).
        let int_f_imp = self.int_f_imp + dt * (-c * input.zdot);
        let t_imp = self.t_imp + dt;
        let eta = Vector2::new(input.zdot, int_f_imp);
        let law = |t: f64| {
            let eta_ref = Vector2::new(self.v_ref, self.int_ref_rate * t);
            match self.cfg.impact.law {
                ImpactLaw::UPi => self.impact.u_pi(&eta, &eta_ref),
                ImpactLaw::ULqt => self.impact.u_lqt(&eta, &eta_ref),
            }
        };
        let mut u = law(t_imp);
        let mut saturated = false;
        let mut t_next = t_imp;
        if self.cfg.sdre.handoff == Handoff::Bumpless {
            // The bound is on the push a blocked reference applies, `D_t |u|`, with the damping
            // in use this cycle: it grows with α (eq. 53), and a velocity bound sized for D_min
            // let the push reach D_max / D_min times the bound while α stays above α_min in
            // impact mode (measured: 60 N, the force abort, with impact control alone). At
            // least the approach speed's push with headroom, so that a fast approach is tracked
            // (the blocked push is part of the impact model's budget).
            let u_max = self.blocked_push_max() / d_t.max(self.cfg.adapt.d_min);
            if u < -u_max {
                // Conditional integration: the reference integral does not run on while the
                // push is saturated (it would release as an overshoot later).
                saturated = true;
                t_next = self.t_imp;
                u = law(t_next).max(-u_max);
            } else if u > u_max {
                saturated = true;
                u = u_max;
            }
        }
        self.int_f_imp = int_f_imp;
        self.t_imp = t_next;
        let u = if u.is_finite() { u } else { 0.0 };
        AxisOutput {
            alpha,
            mode: Mode::Impact,
            k_t: 0.0,
            d_t,
            // Rule 3: x_d = x, ẋ_d = u.
            z_d: input.z,
            zdot_d: u,
            u,
            v_ref: self.v_ref,
            z_c: self.z_c,
            push: -d_t * u,
            force_integral: self.push_integral,
            sdre_solved: false,
            sdre_fallback: None,
            impact_saturated: saturated,
            switched: false,
        }
    }

    fn force_step(
        &mut self,
        input: &AxisInput,
        alpha: f64,
        k_t: f64,
        d_t: f64,
        switched: bool,
        dt: f64,
    ) -> AxisOutput {
        let f = input.f_hat;
        let x = input.z - self.z_c;
        let floor = self.cfg.sdre.kt_floor.max(f64::MIN_POSITIVE);
        let mut out = AxisOutput {
            alpha,
            mode: Mode::Force,
            k_t,
            d_t,
            z_d: input.z,
            zdot_d: 0.0,
            u: 0.0,
            v_ref: self.v_ref,
            z_c: self.z_c,
            push: 0.0,
            force_integral: self.push_integral,
            sdre_solved: false,
            sdre_fallback: None,
            impact_saturated: false,
            switched,
        };
        match self.cfg.sdre.handoff {
            Handoff::Paper => {
                // Rule 1: ∫f̂ and ∫f_ref advance only in force mode.
                self.int_f_hat += dt * f;
                self.int_f_ref += dt * self.f_ref;
                let sol = self.sdre.solve(&SdreInput {
                    f_hat: f,
                    xdot: input.zdot,
                    x,
                    int_f_hat: self.int_f_hat,
                    int_f_ref: self.int_f_ref,
                    k_t,
                    d_t,
                });
                if sol.solvable && sol.u.is_finite() {
                    out.u = sol.u;
                    out.sdre_solved = true;
                    out.force_integral = k_t * sol.g3 * sol.int_e_f;
                } else {
                    // Rule 4 / documented fallback: u = 0, x_d = x.
                    out.sdre_fallback = sol.reason.or(Some(Unsolvable::KtBelowFloor));
                    self.counters.sdre_fallbacks = self.counters.sdre_fallbacks.saturating_add(1);
                }
                out.z_d = input.z + out.u;
                out.push = -k_t * out.u;
            }
            Handoff::Bumpless => {
                let (k_used, g1, g2, g3) = if k_t >= floor {
                    let sol = self.sdre.solve(&SdreInput {
                        f_hat: f,
                        xdot: input.zdot,
                        x,
                        int_f_hat: 0.0,
                        int_f_ref: 0.0,
                        k_t,
                        d_t,
                    });
                    let gains = [sol.g1, sol.g2, sol.g3];
                    if sol.solvable && gains.iter().all(|g| g.is_finite()) {
                        out.sdre_solved = true;
                        (k_t, sol.g1, sol.g2, sol.g3)
                    } else {
                        out.sdre_fallback = sol.reason.or(Some(Unsolvable::Residual));
                        (k_t, 0.0, 0.0, 0.0)
                    }
                } else {
                    // Rule 4: no SDRE below the floor; the push is held through the floor.
                    out.sdre_fallback = Some(Unsolvable::KtBelowFloor);
                    (floor, 0.0, 0.0, 0.0)
                };
                if out.sdre_fallback.is_some() {
                    self.counters.sdre_fallbacks = self.counters.sdre_fallbacks.saturating_add(1);
                }
                // The deformation x of eq. (40). Until the force first reaches f_ref it is the
                // compliant reference from the latched surface (the reference's travel is the
                // deformation of the environment and of the inner loop: the position term is
                // the loop's damping). From then on the reference keeps moving only because the
                // inner loop converges on it (K_pc and the joint integrators, τ ~ 3-4 s on the
                // Panda, several mm at 30 N): that travel is no deformation, and a position
                // term fighting it holds a steady error of (G2/G3) ẋ (1.3 N measured). So x is
                // then the force model's x = -f̂/K_e (eq. 40, offset to be continuous), through
                // a complementary filter that keeps the reference above 1/DEFORMATION_FILTER_S.
                // Velocity form: only increments enter the push, so nothing jumps.
                let mismatch = x + f / self.cfg.sdre.k_e;
                if switched {
                    self.x_bias = 0.0;
                    self.x_bias0 = f64::NAN;
                    self.f_reached = f;
                }
                // "Reached" on the filtered estimate: a single noisy sample is not the force.
                self.f_reached += dt / REACHED_FILTER_S * (f - self.f_reached);
                if self.x_bias0.is_nan() && self.f_reached >= self.f_ref {
                    self.x_bias0 = mismatch;
                }
                if !self.x_bias0.is_nan() {
                    let target = mismatch - self.x_bias0;
                    self.x_bias += dt / DEFORMATION_FILTER_S * (target - self.x_bias);
                }
                let x = x - self.x_bias;
                if switched {
                    // Bumpless transfer: the push continues where the impact law left it.
                    self.push_integral = self.last_push;
                    self.f_shaped = f.max(self.last_push).clamp(0.0, self.f_ref);
                    self.prev_x = x;
                    self.prev_zdot = input.zdot;
                }
                // The reference, optionally shaped from the force at the switch towards f_ref.
                let ramp = self.cfg.sdre.force_ramp_rate * dt;
                self.f_shaped = if self.cfg.sdre.force_ramp_rate > 0.0 {
                    self.f_shaped + (self.f_ref - self.f_shaped).clamp(-ramp, ramp)
                } else {
                    self.f_ref
                };
                // Eq. (39) in velocity form: push = -K_t u = K_t (G1 ẋ + G2 x) + K_t G3 ∫e,
                // advanced by its increment at this cycle's gains, so a change of the gains
                // with α moves nothing by itself.
                let delta = k_used * (g1 * (input.zdot - self.prev_zdot) + g2 * (x - self.prev_x))
                    + dt * k_used * g3 * (self.f_shaped - f);
                // Rule 10: while the estimate reads a lost contact the push is not raised (a
                // sliding part must not wind the integral up while the loss is confirmed).
                let delta = if self.contact_lost {
                    delta.min(0.0)
                } else {
                    delta
                };
                let next = self.push_integral + delta;
                if next.is_finite() {
                    // Anti-windup: never pull on the surface, never push more than 2 f_ref.
                    self.push_integral = next.clamp(0.0, 2.0 * self.f_ref);
                }
                self.prev_x = x;
                self.prev_zdot = input.zdot;
                out.k_t = k_used;
                out.u = -self.push_integral / k_used;
                out.z_d = input.z + out.u;
                out.push = self.push_integral;
                out.force_integral = self.push_integral;
            }
        }
        out
    }
}

/// The lowest force at which α exceeds α_min (at zero velocity for the two-input engine), by
/// bisection on the fuzzy engine (setup). `None` if it never does on the force range.
fn switching_force(
    engine: &Engine,
    inputs: FuzzyInputs,
    p: &SwitchingParams,
    adapt: AdaptParams,
) -> Option<f64> {
    let alpha = |f: f64| match inputs {
        FuzzyInputs::ForceOnly => engine.evaluate1(&[f]).ok(),
        FuzzyInputs::ForceAndVelocity => engine.evaluate1(&[f, 0.0]).ok(),
    };
    let (mut lo, mut hi) = (p.f_l1, p.f_h2);
    if alpha(hi)? <= adapt.alpha_min {
        return None;
    }
    if alpha(lo)? > adapt.alpha_min {
        return Some(lo);
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if alpha(mid)? > adapt.alpha_min {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}
