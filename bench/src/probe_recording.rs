//! A recorded probe for timing `Controller::step` on realistic inputs: the simulated Panda
//! (probe-20n scenario, lockstep) closed through the controller, every cycle's
//! [`ControllerInput`] kept. Replaying the inputs into a fresh controller repeats exactly the
//! computations of the run (the controller is deterministic), free of the simulator's cost.

use osif_control::controller::{Controller, ControllerConfig, ControllerInput, EstimatorKind};
use osif_control::task::TaskParams;
use osif_hal::{Hal, JointVector, TorqueCommand};
use osif_sim::{SimHal, SimPacing, scenario::Scenario};

/// The controller at the recording's start and the inputs of every cycle.
#[derive(Debug, Clone)]
pub struct Recording {
    pub controller: Controller,
    pub inputs: Vec<ControllerInput>,
    /// Cycle at which the probe was started.
    pub start_cycle: usize,
    pub task: TaskParams,
}

/// The probe scenario shipped with the repository.
pub fn probe_scenario() -> Result<Scenario, String> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/scenarios/probe-20n.toml"
    );
    Scenario::from_file(path).map_err(|e| e.to_string())
}

/// Records `cycles` cycles of a probe (tare, approach, impact, force control, hold).
pub fn record_probe(estimator: EstimatorKind, cycles: usize) -> Result<Recording, String> {
    let scenario = probe_scenario()?;
    let mut hal =
        SimHal::from_scenario(&scenario, SimPacing::Lockstep).map_err(|e| e.to_string())?;
    let mut state = hal.read().map_err(|e| e.to_string())?;
    let cfg = ControllerConfig {
        estimator,
        ..ControllerConfig::default()
    };
    let controller = Controller::new(
        cfg,
        hal.nominal_model().clone(),
        &hal.capabilities(),
        &state,
    )
    .map_err(|e| e.to_string())?;
    let mut ctrl = controller.clone();
    let task = TaskParams {
        hold_s: 5.0,
        ..TaskParams::probe()
    };
    let start_cycle = 10;
    let mut out = *ctrl.last_output();
    let mut written = JointVector::zeros();
    let mut inputs = Vec::with_capacity(cycles);
    for k in 0..cycles {
        if k == start_cycle {
            ctrl.start_task(task).map_err(|e| e.to_string())?;
        }
        let input = ControllerInput {
            state,
            tau_written_prev: written,
        };
        inputs.push(input);
        ctrl.step(&input, &mut out);
        written = out.tau_cmd;
        hal.write(&TorqueCommand {
            seq: state.seq,
            tau: written,
        })
        .map_err(|e| e.to_string())?;
        state = hal.read().map_err(|e| e.to_string())?;
    }
    Ok(Recording {
        controller,
        inputs,
        start_cycle,
        task,
    })
}
