//! # osif-control: the OSIF controller as pure maths
//!
//! No IO, threads, clocks or logging. Per-cycle functions are RT-safe: no allocation, no panic,
//! bounded work. Equation numbers are those of Roveda et al., "Sensorless Optimal Switching
//! Impact/Force Controller" (IEEE Access); "corrected" marks where the paper's printed form is
//! wrong and the form used here is the one checked against SciPy and FuzzyLite.
//!
//! Every module runs on the RT thread and denies clippy's `disallowed_types`,
//! `disallowed_methods` and `disallowed_macros` (the lists are in the workspace clippy.toml: no
//! `Vec`, `String`, `Box`, `Rc`/`Arc`, maps, `to_string`, `to_vec`, `collect`, `format!`, `vec!`,
//! `println!`). The one setup-time allocation, boxing the estimator, allows it locally with its
//! reason. The FuzzyLite/TOML engine loader lives with the check tools (osif-bench `fll`).
//!
//! Modules, in Figure 2's order:
//! * Low level (Sec. III-IV): [`ekf`], [`observer`] (momentum-observer baseline), [`wrench`],
//!   [`impedance`], [`joint`].
//! * High level (Sec. V-VIII): [`fuzzy`], [`impact`], [`force`], [`adapt`].
//! * [`osif`]: the eq. (20) switch on the task axis with the runtime rules and the handoff.
//! * [`task`]: the probe and assemble state machines (spec §5).
//! * [`controller`]: [`controller::Controller::step`], the whole Figure-2 chain.
//! * [`motion`]: the jerk-limited trajectories of `osif move` (Ruckig), stepped per cycle.
//! * [`moving`]: the controller's move activity (tare, move, contact stop, hold).
//! * [`reach`]: before a move: inverse kinematics, joint limits, the Cartesian line (not RT).
//! * [`safety`]: the guard of osif-spec §6, the single choke point before the HAL.
//! * [`payload`]: payload identification (mass, COM) from static wrenches at a few wrist
//!   orientations (not per cycle; the tare's payload diagnosis is in [`wrench`]).
//! * [`param`]: what the parameter types share: their validators' error, which names the
//!   field, and the serde form they have as the tables of the daemon's config.

// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod adapt;
pub mod controller;
pub mod ekf;
pub mod force;
pub mod fuzzy;
pub mod impact;
pub mod impedance;
pub mod joint;
pub mod motion;
pub mod moving;
pub mod observer;
pub mod osif;
pub mod param;
pub mod payload;
pub mod reach;
pub mod safety;
pub mod task;
pub mod wrench;
