//! A move on the RT path allocates nothing: the move command applied by osifd's cycle
//! (`Cycle::apply`: `Controller::start_move`), the tare, the trajectory stepped every cycle, the
//! contact stop into a surface and the hold; a joint move interrupted by a stop command; a
//! Cartesian move interrupted by hold (counting global allocator, the RT thread's work only; the
//! planning is the service thread's and allocates freely).

use osif_daemon::svc::{MoveSettings, plan_wire_move};
use osif_msgs::{MoveParamsV1, MoveTarget, RefusalReason};
use osif_rt::channels::RtCommandKind;
use osif_testkit::Watchdog;
use osif_testkit::alloc::{CountingAllocator, allocations_in};
use osif_testkit::closed_loop::{Rig, RobotState};
use osif_testkit::paths::scenario;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn settings(rig: &Rig) -> MoveSettings {
    MoveSettings {
        model: rig.controller().model().clone(),
        config: osif_control::motion::MotionConfig::default(),
    }
}

fn moving(rig: &mut Rig, m: &MoveParamsV1) -> usize {
    let q: [f64; 7] = rig.state().q.into();
    let req = plan_wire_move(&settings(rig), &q, m).unwrap();
    let mut reason = RefusalReason::WrongState;
    let n = allocations_in(|| reason = rig.command(RtCommandKind::Move(req)));
    assert_eq!(reason, RefusalReason::Accepted);
    n
}

fn run_until_holding(rig: &mut Rig, limit: usize) {
    for _ in 0..limit {
        rig.step();
        if rig.robot_state() == RobotState::Holding {
            return;
        }
    }
    panic!("still {:?}", rig.robot_state());
}

#[test]
fn moves_allocate_nothing_on_the_rt_path() {
    let _w = Watchdog::arm(
        "moves_allocate_nothing",
        std::time::Duration::from_secs(300),
    );
    let mut rig = Rig::new(&scenario("probe-soft"), Default::default());
    rig.run(300);
    let p0 = rig.output().tcp_position;
    let mut start_allocations = 0;

    // Down into the surface 3 cm below: contact stop, compliant hold.
    let mut m = MoveParamsV1 {
        target: MoveTarget::Position.as_u32(),
        o_p: [p0.x, p0.y, p0.z - 0.06],
        velocity_scale: 0.2,
        ..MoveParamsV1::zeroed()
    };
    start_allocations += moving(&mut rig, &m);
    run_until_holding(&mut rig, 10_000);
    use osif_control::moving::MoveOutcome;
    assert_eq!(
        rig.output().motion.unwrap().outcome,
        Some(MoveOutcome::ContactStop)
    );

    // Up and aside, interrupted by a hold halfway.
    m.o_p = [p0.x, p0.y + 0.1, p0.z + 0.02];
    m.velocity_scale = 1.0;
    start_allocations += moving(&mut rig, &m);
    rig.run(500);
    rig.command(RtCommandKind::Hold);
    run_until_holding(&mut rig, 10_000);
    assert_eq!(
        rig.output().motion.unwrap().outcome,
        Some(MoveOutcome::Stopped)
    );

    // A joint move, interrupted by a stop.
    let mut q: [f64; 7] = rig.state().q.into();
    q[0] += 0.5;
    let j = MoveParamsV1 {
        target: MoveTarget::Joints.as_u32(),
        q,
        velocity_scale: 1.0,
        ..MoveParamsV1::zeroed()
    };
    start_allocations += moving(&mut rig, &j);
    rig.run(700);
    rig.command(RtCommandKind::Stop);
    run_until_holding(&mut rig, 10_000);
    assert_eq!(
        rig.output().motion.unwrap().outcome,
        Some(MoveOutcome::Stopped)
    );
    assert!(rig.cycle.cycles() > 2000, "{} cycles", rig.cycle.cycles());

    assert_eq!(start_allocations, 0, "the move command allocated");
    assert_eq!(
        rig.allocations, 0,
        "the cycles allocated {} times",
        rig.allocations
    );
    assert_eq!(rig.events.faults, 0);
}
