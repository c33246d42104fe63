//! `sim-speed [SCENARIO] [--seconds S]`: how fast the simulated Panda runs.
//!
//! Loads the scenario (default `config/scenarios/probe-10n.toml`), holds the arm at its start
//! pose with a simple joint PD (the command excludes gravity and friction, as the FCI's does),
//! runs `S` simulated seconds in lockstep with the scenario's physics step, and prints simulated
//! seconds per wall-clock second. `--fixed-step` turns off the free-space macro step.

use clap::Parser;
use osif_hal::{Hal, JointVector, TorqueCommand};
use osif_sim::{SimHal, SimPacing};
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Scenario file.
    #[arg(default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/scenarios/probe-10n.toml"))]
    scenario: String,
    /// Simulated seconds to run.
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// Integrate every cycle at the physics step even in free space (no 1 ms RK4 macro step).
    #[arg(long)]
    fixed_step: bool,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let mut sim = SimHal::from_scenario_file(&args.scenario, SimPacing::Lockstep)?;
    if args.fixed_step {
        sim.set_free_space_macro_step(false);
    }
    let q0 = *sim.plant().q();
    let kp = JointVector::from_column_slice(&[600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0]);
    let kd = JointVector::from_column_slice(&[50.0, 50.0, 50.0, 20.0, 20.0, 20.0, 10.0]);
    let cycles = (args.seconds * 1000.0).round() as u64;
    let t0 = Instant::now();
    let mut worst = 0.0_f64;
    for _ in 0..cycles {
        let s = sim.read()?;
        let tau = (kp.component_mul(&(q0 - s.q)) - kd.component_mul(&s.dq)).zip_map(
            &JointVector::from_column_slice(&[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]),
            |t, l| t.clamp(-l, l),
        );
        sim.write(&TorqueCommand { seq: s.seq, tau })?;
        worst = worst.max((s.q - q0).amax());
    }
    let wall = t0.elapsed().as_secs_f64();
    let simulated = sim.time_s();
    println!(
        "{}: {simulated:.1} s simulated in {wall:.3} s wall: {:.0}x real time ({:.2} us per 1 ms cycle, {} physics steps of {:.0} us per cycle when in contact; max |q - q0| {worst:.2e} rad)",
        args.scenario,
        simulated / wall,
        wall / cycles as f64 * 1e6,
        sim.substeps(),
        sim.plant().dt() * 1e6,
    );
    Ok(())
}
