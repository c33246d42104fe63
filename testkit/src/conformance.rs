//! The HAL conformance suite (architecture rule 8): the contract of [`osif_hal::Hal`], written
//! once as generic checks and run for every implementation (`SimHal` in each pacing and
//! `FaultyHal` in osif-sim's tests, `FrankaHal` against franka-sim in osif-franka's).
//!
//! The contract, as `osif_hal` documents it:
//! * **Capabilities** ([`capabilities_describe_the_build`]) are static: `dof` is [`DOF`], the
//!   period is finite and positive, and they do not change while the HAL runs.
//! * **Read and write** ([`every_read_is_a_finite_new_sample_and_the_write_after_it_is_accepted`]):
//!   a read returns a finite state whose `seq` is newer than the last one's, with
//!   `time_s` advancing by `cycle_s` per `seq`; the write that follows it is accepted;
//!   telemetry (`ground_truth_wrench`, `robot_status`) is finite.
//! * **Refusals** ([`a_non_finite_or_over_limit_command_is_refused_and_changes_nothing`]): a
//!   command with a NaN or infinite torque, or one above the joint's limit (either sign), is
//!   refused with the error naming the joint, and changes nothing: the HAL accepts the next
//!   good command, and a simulator's next state is the one it would have had without the
//!   refused write. A simulator also accepts a torque of exactly its limit.
//! * **Faults** ([`a_fault_stays_latched_until_recover_clears_it`]): a robot fault stays in
//!   `robot_fault` until `recover`, however the loop goes on; meanwhile reads still return a
//!   finite state and writes are dropped (`Ok`, nothing applied: a simulator's arm does not
//!   move whatever is written); `recover` clears it and the next cycles run unfaulted.
//! * **Pacing** ([`the_hal_paces_the_loop_as_its_capabilities_say`]): with
//!   [`Pacing::External`] each read blocks until the robot's next sample; with
//!   [`Pacing::Lockstep`] or [`Pacing::Caller`] the HAL has no clock of its own: each
//!   read/write pair advances it exactly one cycle, however long the caller takes.
//! * **Determinism** ([`a_simulated_hal_repeats_itself`], rule 9): a simulator built the same
//!   way and given the same commands produces bit-identical states.
//!
//! No check asserts an upper bound on wall-clock time (a loaded machine can break any): the
//! pacing check's only clock-based assertion is a lower bound, half a period per read, which
//! load can only exceed.
//!
//! The suite writes zero torques to hold the arm: every osif HAL's commands exclude gravity
//! ([`osif_hal::TorqueConvention::ExcludesGravityAndFriction`]), so the robot holds it.
//!
//! A robot on a real network can fault because the host stalled the test (franka-sim's
//! communication-constraints reflex when this machine is loaded): a [`Subject`] names such a
//! fault ([`Subject::host_may_cause`]); a check that meets it returns [`Disturbed`] and
//! [`run`] repeats it (at most [`Subject::attempts`] times). Any other unexpected fault fails.

use osif_hal::{
    Capabilities, DOF, Hal, HalError, JointState, JointVector, Pacing, RobotFault, TorqueCommand,
};
use std::time::{Duration, Instant};

/// A check met the fault the host can cause (see the module docs): repeat it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Disturbed {
    /// The fault.
    pub fault: RobotFault,
    /// What the check was doing.
    pub during: &'static str,
}

/// What a check returns: `Ok`, or disturbed by the host. A contract violation panics.
pub type Checked = Result<(), Disturbed>;

/// Drives a HAL until its robot faults (see [`Subject::faults_with`]).
type Provoke<'a, H> = Box<dyn FnMut(&mut H) + 'a>;

/// A HAL implementation under test: how to build one and what the suite may assume.
pub struct Subject<'a, H: Hal> {
    name: String,
    make: Box<dyn FnMut() -> H + 'a>,
    provoke: Option<Provoke<'a, H>>,
    deterministic: bool,
    host_fault: Option<RobotFault>,
    cycles: usize,
    attempts: usize,
}

impl<H: Hal> std::fmt::Debug for Subject<'_, H> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subject")
            .field("name", &self.name)
            .field("deterministic", &self.deterministic)
            .field("faults", &self.provoke.is_some())
            .field("host_fault", &self.host_fault)
            .field("cycles", &self.cycles)
            .finish()
    }
}

impl<'a, H: Hal> Subject<'a, H> {
    /// `make` builds a fresh HAL, ready for its first read (a simulator: the same one on every
    /// call).
    pub fn new(name: impl Into<String>, make: impl FnMut() -> H + 'a) -> Self {
        Self {
            name: name.into(),
            make: Box::new(make),
            provoke: None,
            deterministic: false,
            host_fault: None,
            cycles: 200,
            attempts: 3,
        }
    }

    /// The same construction and the same commands give the same states (a simulator): the
    /// checks then also compare twin runs.
    pub fn deterministic(mut self) -> Self {
        self.deterministic = true;
        self
    }

    /// How to make the robot fault on its own (a joint driven into its limit, a stalled
    /// loop): `provoke` drives the HAL, after some ordinary cycles, until `robot_fault` is
    /// `Some`. Without it the fault check is skipped.
    pub fn faults_with(mut self, provoke: impl FnMut(&mut H) + 'a) -> Self {
        self.provoke = Some(Box::new(provoke));
        self
    }

    /// `fault` may be caused by the host alone (a loaded machine stalling the test): a check
    /// that meets it is repeated instead of failed.
    pub fn host_may_cause(mut self, fault: RobotFault) -> Self {
        self.host_fault = Some(fault);
        self
    }

    /// Cycles each check runs (200 unless set).
    pub fn cycles(mut self, n: usize) -> Self {
        self.cycles = n.max(10);
        self
    }

    /// How often a disturbed check is run before it fails (3 unless set).
    pub fn attempts(mut self, n: usize) -> Self {
        self.attempts = n.max(1);
        self
    }

    /// The subject's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    fn make(&mut self) -> H {
        (self.make)()
    }

    /// `Ok` when no fault is latched; [`Disturbed`] for the host's fault; a panic for any other.
    fn no_fault(&self, hal: &H, during: &'static str) -> Checked {
        match hal.robot_fault() {
            None => Ok(()),
            Some(f) if Some(f) == self.host_fault => Err(Disturbed { fault: f, during }),
            Some(f) => panic!("{}: unexpected robot fault {f:?} while {during}", self.name),
        }
    }

    /// A read that must succeed and be finite, on an unfaulted robot.
    fn read(&self, hal: &mut H, during: &'static str) -> Result<JointState, Disturbed> {
        let s = hal
            .read()
            .unwrap_or_else(|e| panic!("{}: read failed while {during}: {e}", self.name));
        assert_finite(&self.name, &s, during);
        self.no_fault(hal, during)?;
        Ok(s)
    }

    /// A write that must be accepted, on an unfaulted robot.
    fn write(&self, hal: &mut H, cmd: &TorqueCommand, during: &'static str) -> Checked {
        match hal.write(cmd) {
            Ok(()) => self.no_fault(hal, during),
            Err(HalError::Fault(f)) if Some(f) == self.host_fault => {
                Err(Disturbed { fault: f, during })
            }
            Err(e) => panic!("{}: write refused while {during}: {e}", self.name),
        }
    }

    /// One ordinary cycle holding the arm: the state read.
    fn hold(&self, hal: &mut H, during: &'static str) -> Result<JointState, Disturbed> {
        let s = self.read(hal, during)?;
        self.write(hal, &zero(s.seq), during)?;
        Ok(s)
    }
}

fn zero(seq: u64) -> TorqueCommand {
    TorqueCommand {
        seq,
        tau: JointVector::zeros(),
    }
}

fn assert_finite(name: &str, s: &JointState, during: &str) {
    let finite = s.time_s.is_finite()
        && s.q.iter().all(|v| v.is_finite())
        && s.dq.iter().all(|v| v.is_finite())
        && s.tau_j.iter().all(|v| v.is_finite())
        && s.tau_ext_sensor.iter().all(|v| v.is_finite());
    assert!(finite, "{name}: a non-finite state while {during}: {s:?}");
}

/// Runs `check` on `subject`, again while the host disturbs it (at most `attempts` times).
pub fn run<'a, H: Hal>(
    check: impl Fn(&mut Subject<'a, H>) -> Checked,
    subject: &mut Subject<'a, H>,
) {
    for attempt in 1..=subject.attempts {
        match check(subject) {
            Ok(()) => return,
            Err(d) => println!(
                "{}: attempt {attempt} disturbed by the host ({:?} while {}), repeating",
                subject.name, d.fault, d.during
            ),
        }
    }
    panic!(
        "{}: every one of {} attempts was disturbed by the host",
        subject.name, subject.attempts
    );
}

/// Every check of the suite on `subject`, one after the other (each with [`run`]).
pub fn conformance<H: Hal>(subject: &mut Subject<'_, H>) {
    run(capabilities_describe_the_build, subject);
    run(
        every_read_is_a_finite_new_sample_and_the_write_after_it_is_accepted,
        subject,
    );
    run(
        a_non_finite_or_over_limit_command_is_refused_and_changes_nothing,
        subject,
    );
    run(a_fault_stays_latched_until_recover_clears_it, subject);
    run(the_hal_paces_the_loop_as_its_capabilities_say, subject);
    run(a_simulated_hal_repeats_itself, subject);
}

/// `dof` is [`DOF`], `cycle_s` finite and positive, and the capabilities are the same after
/// the HAL has run.
pub fn capabilities_describe_the_build<H: Hal>(s: &mut Subject<'_, H>) -> Checked {
    let mut hal = s.make();
    let caps = hal.capabilities();
    assert_eq!(caps.dof, DOF, "{}: {caps:?}", s.name);
    assert!(
        caps.cycle_s.is_finite() && caps.cycle_s > 0.0 && caps.cycle_s <= 1.0,
        "{}: cycle_s {}",
        s.name,
        caps.cycle_s
    );
    for _ in 0..10 {
        s.hold(&mut hal, "running")?;
    }
    assert_eq!(hal.capabilities(), caps, "{}: capabilities changed", s.name);
    Ok(())
}

/// `seq` strictly increases from read to read, `time_s` by `cycle_s` per `seq` step; without
/// a clock of its own (lockstep, caller-paced) the HAL advances exactly one `seq` per cycle.
fn assert_advances(name: &str, caps: &Capabilities, prev: &JointState, s: &JointState) {
    assert!(
        s.seq > prev.seq,
        "{name}: seq {} after {}: not a new sample",
        s.seq,
        prev.seq
    );
    if caps.pacing != Pacing::External {
        assert_eq!(
            s.seq,
            prev.seq + 1,
            "{name}: a cycle skipped without a clock"
        );
    }
    let dt = s.time_s - prev.time_s;
    let expected = (s.seq - prev.seq) as f64 * caps.cycle_s;
    assert!(
        (dt - expected).abs() <= 1e-9 * s.time_s.abs().max(1.0),
        "{name}: time advanced {dt} s over {} samples of {} s",
        s.seq - prev.seq,
        caps.cycle_s
    );
}

/// Every read returns a finite state newer than the last; the zero-torque write after it is
/// accepted; the telemetry is finite; nothing faults.
pub fn every_read_is_a_finite_new_sample_and_the_write_after_it_is_accepted<H: Hal>(
    s: &mut Subject<'_, H>,
) -> Checked {
    let mut hal = s.make();
    let caps = hal.capabilities();
    let mut prev = s.hold(&mut hal, "reading")?;
    for _ in 0..s.cycles {
        let state = s.hold(&mut hal, "reading")?;
        assert_advances(&s.name, &caps, &prev, &state);
        if let Some(w) = hal.ground_truth_wrench() {
            assert!(w.iter().all(|v| v.is_finite()), "{}: wrench {w:?}", s.name);
        }
        if let Some(st) = hal.robot_status() {
            assert!(
                (0.0..=1.0).contains(&st.command_success_rate),
                "{}: {st:?}",
                s.name
            );
        }
        prev = state;
    }
    Ok(())
}

/// The commands refused on joint `j`: NaN and ±∞, then ±1e9 N m (above any joint's limit).
fn refused_on(j: usize) -> [(JointVector, bool); 5] {
    let with = |v: f64| {
        let mut tau = JointVector::zeros();
        tau[j] = v;
        tau
    };
    [
        (with(f64::NAN), false),
        (with(f64::INFINITY), false),
        (with(f64::NEG_INFINITY), false),
        (with(1e9), true),
        (with(-1e9), true),
    ]
}

/// Writes every refused command of joint `j` after one read; the joint's limit as the HAL
/// reported it (the same for either sign).
fn refuse_all<H: Hal>(name: &str, hal: &mut H, seq: u64, j: usize) -> f64 {
    let mut limit = None;
    for (tau, over) in refused_on(j) {
        let joint = j as u8;
        match (hal.write(&TorqueCommand { seq, tau }), over) {
            (Err(HalError::NonFiniteCommand { joint: named }), false) => {
                assert_eq!(
                    named, joint,
                    "{name}: the error names joint {named}, not {j}"
                );
            }
            (
                Err(HalError::CommandOverLimit {
                    joint: named,
                    value,
                    limit: l,
                }),
                true,
            ) => {
                assert_eq!(
                    named, joint,
                    "{name}: the error names joint {named}, not {j}"
                );
                assert_eq!(value, tau[j], "{name}: the error's value");
                assert!(l.is_finite() && l > 0.0, "{name}: joint {j} limit {l}");
                assert!(
                    limit.is_none_or(|m| m == l),
                    "{name}: joint {j} has limits {limit:?} and {l}"
                );
                limit = Some(l);
            }
            (other, _) => panic!("{name}: joint {j} torque {} gave {other:?}", tau[j]),
        }
    }
    limit.expect("two over-limit commands were refused")
}

/// NaN, ±∞ and ±1e9 N m on each joint are refused with the error naming the joint and the
/// limit; nothing changes: the robot does not fault, the next good command is accepted, and
/// (a simulator) the next state is the one it would have had without the refused writes,
/// just above the limit is refused too, and exactly the limit is accepted.
pub fn a_non_finite_or_over_limit_command_is_refused_and_changes_nothing<H: Hal>(
    s: &mut Subject<'_, H>,
) -> Checked {
    let name = s.name.clone();
    let mut hal = s.make();
    let mut twin = s.deterministic.then(|| s.make());
    for _ in 0..5 {
        s.hold(&mut hal, "settling")?;
        if let Some(t) = twin.as_mut() {
            s.hold(t, "settling")?;
        }
    }
    let mut limits = [0.0; DOF];
    for (j, limit) in limits.iter_mut().enumerate() {
        let state = s.read(&mut hal, "refusing")?;
        *limit = refuse_all(&name, &mut hal, state.seq, j);
        s.no_fault(&hal, "refusing")?;
        if let Some(t) = twin.as_mut() {
            // The twin gets no write at all this cycle.
            assert_eq!(s.read(t, "refusing")?, state, "{name}: the twins diverged");
        }
        // Nothing changed: the same good command is accepted, and the twin that never saw
        // the refused ones reads what this HAL reads.
        let next = s.hold(&mut hal, "writing after a refusal")?;
        if let Some(t) = twin.as_mut() {
            let twin_next = s.hold(t, "writing after a refusal")?;
            assert_eq!(
                next, twin_next,
                "{name}: a refused command on joint {j} changed the next state"
            );
        }
    }
    println!("{name}: torque limits {limits:?} N m");
    if s.deterministic {
        for (j, &limit) in limits.iter().enumerate() {
            let state = s.read(&mut hal, "probing the limit")?;
            let mut tau = JointVector::zeros();
            tau[j] = limit.next_up();
            assert!(
                matches!(
                    hal.write(&TorqueCommand {
                        seq: state.seq,
                        tau
                    }),
                    Err(HalError::CommandOverLimit { .. })
                ),
                "{name}: joint {j} accepted {} N m above its limit {limit}",
                tau[j]
            );
            for sign in [1.0, -1.0] {
                tau[j] = sign * limit;
                let state = s.read(&mut hal, "probing the limit")?;
                s.write(
                    &mut hal,
                    &TorqueCommand {
                        seq: state.seq,
                        tau,
                    },
                    "writing exactly the limit",
                )?;
            }
        }
    }
    Ok(())
}

/// `provoke` faults the robot; the fault stays through `cycles` more cycles while reads stay
/// finite and writes are dropped (a simulator's arm does not move whatever is written, the
/// same in a twin written zero torques); `recover` clears it and `cycles` unfaulted cycles
/// follow.
pub fn a_fault_stays_latched_until_recover_clears_it<H: Hal>(s: &mut Subject<'_, H>) -> Checked {
    let Some(mut provoke) = s.provoke.take() else {
        println!("{}: no way to provoke a fault given; skipped", s.name);
        return Ok(());
    };
    let result = latch_and_recover(s, &mut provoke);
    s.provoke = Some(provoke);
    result
}

fn latch_and_recover<H: Hal>(s: &mut Subject<'_, H>, provoke: &mut Provoke<'_, H>) -> Checked {
    let name = s.name.clone();
    let mut hal = s.make();
    let mut twin = s.deterministic.then(|| s.make());
    for _ in 0..20 {
        s.hold(&mut hal, "running before the fault")?;
    }
    provoke(&mut hal);
    let fault = hal
        .robot_fault()
        .unwrap_or_else(|| panic!("{name}: provoked, and robot_fault is None"));
    if let Some(t) = twin.as_mut() {
        for _ in 0..20 {
            s.hold(t, "running before the fault")?;
        }
        provoke(t);
        assert_eq!(t.robot_fault(), Some(fault), "{name}: the twins diverged");
    }
    println!("{name}: provoked {fault:?}");
    let mut last = hal.read().expect("a faulted robot still reads");
    let mut twin_last = twin
        .as_mut()
        .map(|t| t.read().expect("a faulted robot still reads"));
    for k in 0..s.cycles {
        assert_eq!(
            hal.robot_fault(),
            Some(fault),
            "{name}: fault lost after {k} cycles"
        );
        assert_finite(&name, &last, "faulted");
        // Something the robot would move with, if it applied it; the twin gets zero torque.
        let mut tau = JointVector::zeros();
        tau[k % DOF] = if k % 2 == 0 { 2.0 } else { -2.0 };
        assert_eq!(
            hal.write(&TorqueCommand { seq: last.seq, tau }),
            Ok(()),
            "{name}: a write while faulted is dropped, not refused"
        );
        let state = hal.read().expect("a faulted robot still reads");
        assert!(state.seq >= last.seq, "{name}: seq went back while faulted");
        if let (Some(t), Some(tl)) = (twin.as_mut(), twin_last.as_mut()) {
            assert_eq!(
                t.write(&zero(tl.seq)),
                Ok(()),
                "{name}: twin write while faulted"
            );
            *tl = t.read().expect("a faulted robot still reads");
            assert_eq!(
                state, *tl,
                "{name}: a command written while faulted moved the arm"
            );
        }
        last = state;
    }
    assert_eq!(hal.robot_fault(), Some(fault), "{name}: fault lost");
    hal.recover()
        .unwrap_or_else(|e| panic!("{name}: recover from {fault:?} failed: {e}"));
    s.no_fault(&hal, "recovering")?;
    let mut prev = s.hold(&mut hal, "running after recover")?;
    for _ in 0..s.cycles {
        let state = s.hold(&mut hal, "running after recover")?;
        assert!(state.seq > prev.seq, "{name}: seq stands after recover");
        prev = state;
    }
    Ok(())
}

/// External pacing: each read blocks until the robot's next sample: every read returns a newer
/// one, and `cycles` reads take at least half a period each (a lower bound: a loaded machine
/// only takes longer). Lockstep and caller pacing: the HAL has no clock: each read/write pair
/// advances exactly one cycle however long the caller pauses (a simulator: the same states as
/// a twin run without pauses).
pub fn the_hal_paces_the_loop_as_its_capabilities_say<H: Hal>(s: &mut Subject<'_, H>) -> Checked {
    let name = s.name.clone();
    let mut hal = s.make();
    let caps = hal.capabilities();
    let mut prev = s.hold(&mut hal, "pacing")?;
    match caps.pacing {
        Pacing::External => {
            let start = Instant::now();
            for _ in 0..s.cycles {
                let state = s.hold(&mut hal, "pacing")?;
                assert_advances(&name, &caps, &prev, &state);
                prev = state;
            }
            let elapsed = start.elapsed();
            let floor = Duration::from_secs_f64(0.5 * caps.cycle_s * s.cycles as f64);
            println!("{name}: {} paced reads in {elapsed:?}", s.cycles);
            assert!(
                elapsed >= floor,
                "{name}: {} reads returned in {elapsed:?}: the HAL does not block for the \
                 robot's samples (at least {floor:?})",
                s.cycles
            );
        }
        Pacing::Lockstep | Pacing::Caller => {
            let mut twin = s.deterministic.then(|| s.make());
            if let Some(t) = twin.as_mut() {
                s.hold(t, "pacing")?;
            }
            let pause = Duration::from_secs_f64(3.0 * caps.cycle_s);
            for k in 0..s.cycles.min(50) {
                if k % 5 == 0 {
                    std::thread::sleep(pause);
                }
                let state = s.hold(&mut hal, "pacing")?;
                assert_advances(&name, &caps, &prev, &state);
                if let Some(t) = twin.as_mut() {
                    let ts = s.hold(t, "pacing")?;
                    assert_eq!(
                        state, ts,
                        "{name}: a paused run differs from one without pauses"
                    );
                }
                prev = state;
            }
        }
    }
    Ok(())
}

/// A simulator built the same way and given the same commands (a torque pattern of a few N m)
/// produces bit-identical states and ground truth; skipped for a real robot.
pub fn a_simulated_hal_repeats_itself<H: Hal>(s: &mut Subject<'_, H>) -> Checked {
    if !s.deterministic {
        println!("{}: not a simulator; skipped", s.name);
        return Ok(());
    }
    let name = s.name.clone();
    let (mut a, mut b) = (s.make(), s.make());
    let mut moved = false;
    let mut first = None;
    for k in 0..s.cycles {
        let tau = JointVector::from_fn(|i, _| 2.0 * ((k as f64) * 0.01 + i as f64).sin());
        let (sa, sb) = (s.read(&mut a, "repeating")?, s.read(&mut b, "repeating")?);
        assert_eq!(sa, sb, "{name}: cycle {k} differs");
        assert_eq!(
            a.ground_truth_wrench(),
            b.ground_truth_wrench(),
            "{name}: cycle {k}"
        );
        moved |= first.is_some_and(|q0: JointVector| q0 != sa.q);
        first.get_or_insert(sa.q);
        s.write(&mut a, &TorqueCommand { seq: sa.seq, tau }, "repeating")?;
        s.write(&mut b, &TorqueCommand { seq: sb.seq, tau }, "repeating")?;
    }
    assert!(
        moved,
        "{name}: the arm never moved: the comparison proves nothing"
    );
    Ok(())
}

/// One `#[test]` per check of the suite for the [`Subject`] that `$subject` builds (an
/// expression evaluated in each test). Use it inside a module named after the subject:
///
/// ```text
/// mod sim_hal_in_lockstep {
///     osif_testkit::hal_conformance_tests!(super::lockstep());
/// }
/// ```
#[macro_export]
macro_rules! hal_conformance_tests {
    ($subject:expr) => {
        #[test]
        fn capabilities_describe_the_build() {
            $crate::conformance::run(
                $crate::conformance::capabilities_describe_the_build,
                &mut $subject,
            );
        }

        #[test]
        fn every_read_is_a_finite_new_sample_and_the_write_after_it_is_accepted() {
            $crate::conformance::run(
                $crate::conformance::every_read_is_a_finite_new_sample_and_the_write_after_it_is_accepted,
                &mut $subject,
            );
        }

        #[test]
        fn a_non_finite_or_over_limit_command_is_refused_and_changes_nothing() {
            $crate::conformance::run(
                $crate::conformance::a_non_finite_or_over_limit_command_is_refused_and_changes_nothing,
                &mut $subject,
            );
        }

        #[test]
        fn a_fault_stays_latched_until_recover_clears_it() {
            $crate::conformance::run(
                $crate::conformance::a_fault_stays_latched_until_recover_clears_it,
                &mut $subject,
            );
        }

        #[test]
        fn the_hal_paces_the_loop_as_its_capabilities_say() {
            $crate::conformance::run(
                $crate::conformance::the_hal_paces_the_loop_as_its_capabilities_say,
                &mut $subject,
            );
        }

        #[test]
        fn a_simulated_hal_repeats_itself() {
            $crate::conformance::run(
                $crate::conformance::a_simulated_hal_repeats_itself,
                &mut $subject,
            );
        }
    };
}
