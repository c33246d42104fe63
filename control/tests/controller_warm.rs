//! `Controller::warm` and the simulated Panda's `Hal::warm` (`[rt] warm-compute`: the dry pass
//! in the RT loop's spin before a deadline) change nothing and allocate nothing: a probe run
//! with the warm pass before every cycle is bit-identical to one without, and the passes
//! allocate nothing (counting global allocator, as `controller_properties.rs`).

use osif_control::task::TaskParams;
use osif_testkit::alloc::{CountingAllocator, allocations_in};
use osif_testkit::closed_loop::Rig;
use osif_testkit::paths::scenario;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn the_warm_pass_changes_nothing_and_allocates_nothing() {
    let s = scenario("probe-20n");
    let mut plain = Rig::new(&s, Default::default());
    let mut warmed = Rig::new(&s, Default::default());
    let mut warm_allocations = 0;
    // 12 s: tare, approach, contact, hold, retract (the 20 N probe is 1.5 cm above).
    for k in 0..12_000 {
        if k == 10 {
            plain.start_task(TaskParams::probe());
            warmed.start_task(TaskParams::probe());
        }
        let cycle = &mut warmed.cycle;
        warm_allocations += allocations_in(|| cycle.warm());
        plain.step();
        warmed.step();
        assert_eq!(
            plain.output().tau_cmd,
            warmed.output().tau_cmd,
            "cycle {k}: the command"
        );
        assert_eq!(plain.state().q, warmed.state().q, "cycle {k}: the state");
    }
    assert_eq!(warm_allocations, 0, "allocations in the warm passes");
    assert!(!warmed.faulted(), "fault {:?}", warmed.events);
    assert!(
        warmed.controller().axis().counters().phase_switches >= 1,
        "it made contact"
    );
    assert_eq!(
        plain.output().f_hat.to_bits(),
        warmed.output().f_hat.to_bits()
    );
}
