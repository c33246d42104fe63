//! Fault injection for tests: [`FaultyHal`] wraps any [`Hal`] and, on a schedule counted in
//! reads, corrupts what the control loop sees, while it records every torque the loop writes.
//!
//! Faults ([`Injection`]), each active for the reads `from_read .. from_read + reads` (read 0 is
//! the first read after construction, normally the setup read; read `k` is then cycle `k` of
//! the loop):
//! * [`Injection::NanState`]: joint `joint`'s position reads NaN.
//! * [`Injection::StaleState`]: the last state read before the fault is repeated (same `seq`,
//!   same values) while the robot underneath keeps moving (a frozen state packet).
//! * [`Injection::DropCycles`]: every read skips `n` robot cycles (the inner HAL is read `n + 1`
//!   times; the simulator runs the skipped cycles on the held command), so `seq` jumps by
//!   `n + 1`.
//! * [`Injection::NoiseBurst`]: seeded uniform noise of ±`q_amp` rad on every joint position and
//!   ±`tau_amp` N m on the measured torques (`tau_j`, `tau_ext_sensor`).
//! * [`Injection::EncoderJump`]: joint `joint`'s position reads `rad` off (a slipped encoder).
//!
//! Every [`Hal::write`] is checked before it is forwarded (and forwarded unchanged, so the
//! inner HAL's own refusals still apply): [`WriteLog`] counts the writes, the non-finite and
//! over-limit ones (against the limits given at construction, normally the HAL's effort
//! limits), the largest |τ_i| / τ_max,i and the largest per-cycle step, and keeps the commands
//! themselves up to a capacity reserved at construction (no allocation in the loop).
//!
//! Test tooling: RT-safe (no allocation, no syscall) but not meant for a real robot.

use osif_hal::{
    Capabilities, DOF, Hal, HalError, JointState, JointVector, RobotFault, RobotStatus,
    TorqueCommand,
};

/// What is injected (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Injection {
    /// Joint `joint` (0-based) reads a NaN position.
    NanState { joint: usize },
    /// The last state before the fault is repeated (same seq, same values).
    StaleState,
    /// Each read skips `n` robot cycles.
    DropCycles { n: u32 },
    /// Uniform noise: ±`q_amp` rad on q, ±`tau_amp` N m on `tau_j` and `tau_ext_sensor`.
    NoiseBurst { q_amp: f64, tau_amp: f64 },
    /// Joint `joint`'s position reads `rad` off.
    EncoderJump { joint: usize, rad: f64 },
}

/// One scheduled fault: `injection` on reads `from_read .. from_read + reads`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    pub injection: Injection,
    pub from_read: u64,
    /// How many reads it lasts (`u64::MAX`: for good).
    pub reads: u64,
}

impl Schedule {
    fn active(&self, read: u64) -> bool {
        read >= self.from_read && read - self.from_read < self.reads
    }
}

/// What was written through the wrapper.
#[derive(Debug, Clone, PartialEq)]
pub struct WriteLog {
    /// Writes seen.
    pub writes: u64,
    /// Writes the inner HAL refused.
    pub refused: u64,
    /// Writes with a NaN or infinite component.
    pub non_finite: u64,
    /// Writes with a component above its limit.
    pub over_limit: u64,
    /// Largest `|τ_i| / τ_max,i` over all finite writes.
    pub max_ratio: f64,
    /// Largest `|τ_i(k) - τ_i(k-1)|` between consecutive writes, N m.
    pub max_step: f64,
    /// The first non-finite or over-limit command, with its write index.
    pub first_bad: Option<(u64, TorqueCommand)>,
    /// The commands, up to the capacity reserved at construction.
    pub commands: Vec<TorqueCommand>,
    last: Option<JointVector>,
}

/// A [`Hal`] that injects faults into what is read and records what is written.
#[derive(Debug)]
pub struct FaultyHal<H: Hal> {
    inner: H,
    tau_max: JointVector,
    schedule: Vec<Schedule>,
    reads: u64,
    frozen: Option<JointState>,
    last_good: Option<JointState>,
    rng: u64,
    log: WriteLog,
}

impl<H: Hal> FaultyHal<H> {
    /// Wraps `inner`; `tau_max` are the limits the writes are checked against; `record` is how
    /// many commands to keep (setup: reserves them).
    pub fn new(inner: H, tau_max: JointVector, record: usize) -> Self {
        Self {
            inner,
            tau_max,
            schedule: Vec::new(),
            reads: 0,
            frozen: None,
            last_good: None,
            rng: 0x9E37_79B9_7F4A_7C15,
            log: WriteLog {
                writes: 0,
                refused: 0,
                non_finite: 0,
                over_limit: 0,
                max_ratio: 0.0,
                max_step: 0.0,
                first_bad: None,
                commands: Vec::with_capacity(record),
                last: None,
            },
        }
    }

    /// Adds a fault to the schedule (setup).
    pub fn inject(mut self, injection: Injection, from_read: u64, reads: u64) -> Self {
        self.schedule.push(Schedule {
            injection,
            from_read,
            reads,
        });
        self
    }

    /// The wrapped HAL.
    pub fn inner(&self) -> &H {
        &self.inner
    }

    /// The wrapped HAL, mutable (e.g. to change the simulated world mid-run).
    pub fn inner_mut(&mut self) -> &mut H {
        &mut self.inner
    }

    /// Reads so far (the index the next read gets).
    pub fn reads(&self) -> u64 {
        self.reads
    }

    /// What was written.
    pub fn log(&self) -> &WriteLog {
        &self.log
    }

    /// Whether any fault is active on read `read`.
    pub fn active(&self, read: u64) -> bool {
        self.schedule.iter().any(|s| s.active(read))
    }

    /// Uniform in [-1, 1) (xorshift64*).
    fn uniform(&mut self) -> f64 {
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        let x = self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
        (x as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

impl<H: Hal> Hal for FaultyHal<H> {
    fn capabilities(&self) -> Capabilities {
        self.inner.capabilities()
    }

    fn read(&mut self) -> Result<JointState, HalError> {
        let k = self.reads;
        self.reads += 1;
        let mut drop = 0;
        for s in &self.schedule {
            if let (true, Injection::DropCycles { n }) = (s.active(k), s.injection) {
                drop = n;
            }
        }
        for _ in 0..drop {
            self.inner.read()?;
        }
        let mut state = self.inner.read()?;
        let mut stale = false;
        for i in 0..self.schedule.len() {
            let s = self.schedule[i];
            if !s.active(k) {
                continue;
            }
            match s.injection {
                Injection::NanState { joint } => {
                    if joint < DOF {
                        state.q[joint] = f64::NAN;
                    }
                }
                Injection::StaleState => stale = true,
                Injection::DropCycles { .. } => {}
                Injection::NoiseBurst { q_amp, tau_amp } => {
                    for j in 0..DOF {
                        state.q[j] += q_amp * self.uniform();
                        state.tau_j[j] += tau_amp * self.uniform();
                        state.tau_ext_sensor[j] += tau_amp * self.uniform();
                    }
                }
                Injection::EncoderJump { joint, rad } => {
                    if joint < DOF {
                        state.q[joint] += rad;
                    }
                }
            }
        }
        if stale {
            let frozen = *self.frozen.get_or_insert(self.last_good.unwrap_or(state));
            return Ok(frozen);
        }
        self.frozen = None;
        self.last_good = Some(state);
        Ok(state)
    }

    fn write(&mut self, command: &TorqueCommand) -> Result<(), HalError> {
        let l = &mut self.log;
        let index = l.writes;
        l.writes += 1;
        let mut bad = false;
        if command.tau.iter().any(|v| !v.is_finite()) {
            l.non_finite += 1;
            bad = true;
        } else {
            let mut over = false;
            for i in 0..DOF {
                let r = command.tau[i].abs() / self.tau_max[i];
                l.max_ratio = l.max_ratio.max(r);
                over |= r > 1.0;
                if let Some(last) = l.last {
                    l.max_step = l.max_step.max((command.tau[i] - last[i]).abs());
                }
            }
            if over {
                l.over_limit += 1;
                bad = true;
            }
            l.last = Some(command.tau);
        }
        if bad && l.first_bad.is_none() {
            l.first_bad = Some((index, *command));
        }
        if l.commands.len() < l.commands.capacity() {
            l.commands.push(*command);
        }
        let r = self.inner.write(command);
        if r.is_err() {
            self.log.refused += 1;
        }
        r
    }

    fn ground_truth_wrench(&self) -> Option<[f64; 6]> {
        self.inner.ground_truth_wrench()
    }

    fn robot_fault(&self) -> Option<RobotFault> {
        self.inner.robot_fault()
    }

    fn robot_status(&self) -> Option<RobotStatus> {
        self.inner.robot_status()
    }

    fn recover(&mut self) -> Result<(), HalError> {
        self.inner.recover()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{SimHal, SimPacing};

    fn sim() -> SimHal {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let path = dir.join("../config/scenarios/free.toml");
        SimHal::from_scenario_file(path, SimPacing::Lockstep).unwrap()
    }

    fn hold(h: &mut impl Hal, seq: u64) {
        h.write(&TorqueCommand {
            seq,
            tau: JointVector::zeros(),
        })
        .unwrap();
    }

    #[test]
    fn each_injection_changes_what_is_read_and_only_while_scheduled() {
        let sim = sim();
        let tau_max = sim.nominal_model().limits().effort;
        let mut h = FaultyHal::new(sim, tau_max, 16)
            .inject(Injection::StaleState, 2, 2)
            .inject(Injection::DropCycles { n: 4 }, 5, 1)
            .inject(Injection::NanState { joint: 3 }, 7, 1)
            .inject(Injection::EncoderJump { joint: 1, rad: 0.1 }, 8, 1)
            .inject(
                Injection::NoiseBurst {
                    q_amp: 0.01,
                    tau_amp: 1.0,
                },
                9,
                1,
            );
        let mut seqs = Vec::new();
        let mut states = Vec::new();
        for _ in 0..11 {
            let s = h.read().unwrap();
            seqs.push(s.seq);
            states.push(s);
            hold(&mut h, s.seq);
        }
        // Reads 2 and 3 repeat read 1; read 5 skips 4 cycles.
        assert_eq!(seqs, vec![0, 1, 1, 1, 4, 9, 10, 11, 12, 13, 14]);
        assert_eq!(states[2], states[1]);
        assert_eq!(states[3], states[1]);
        assert!(states[7].q[3].is_nan());
        assert!(
            states[7]
                .q
                .iter()
                .enumerate()
                .all(|(i, v)| i == 3 || v.is_finite())
        );
        assert!((states[8].q[1] - states[6].q[1] - 0.1).abs() < 1e-3);
        assert!((states[9].q - states[6].q).amax() > 1e-3);
        assert!((states[10].q - states[6].q).amax() < 1e-3);
        assert_eq!(h.log().writes, 11);
        assert_eq!(h.log().commands.len(), 11);
        assert_eq!(h.log().first_bad, None);
    }

    #[test]
    fn bad_writes_are_counted_and_still_refused_by_the_inner_hal() {
        let sim = sim();
        let tau_max = sim.nominal_model().limits().effort;
        let mut h = FaultyHal::new(sim, tau_max, 0);
        let s = h.read().unwrap();
        let mut tau = JointVector::zeros();
        tau[4] = 12.5;
        assert!(h.write(&TorqueCommand { seq: s.seq, tau }).is_err());
        tau[4] = f64::NAN;
        assert!(h.write(&TorqueCommand { seq: s.seq, tau }).is_err());
        let l = h.log();
        assert_eq!(
            (l.writes, l.over_limit, l.non_finite, l.refused),
            (2, 1, 1, 2)
        );
        assert_eq!(l.first_bad.map(|b| b.0), Some(0));
        assert!(l.max_ratio > 1.0);
        assert!(l.commands.is_empty());
    }
}
