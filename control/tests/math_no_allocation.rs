//! The high-level laws evaluate without allocating: fuzzy α, the SDRE solve, the impact laws and
//! the adaptation, over 1e4 evaluations after construction (counting global allocator); and the
//! switching engines are built without allocating.

use nalgebra::Vector2;
use osif_control::adapt::AdaptParams;
use osif_control::force::{Sdre, SdreInput, SdreParams};
use osif_control::fuzzy::{Engine, SwitchingParams};
use osif_control::impact::{ImpactLqr, ImpactParams};
use osif_testkit::alloc::{CountingAllocator, allocations_in};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn fuzzy_sdre_impact_and_adaptation_allocate_nothing_per_evaluation() {
    let force_only = Engine::osif_force_only(&SwitchingParams::default()).unwrap();
    let two_input = Engine::osif_two_input(&SwitchingParams::default()).unwrap();
    let sdre = Sdre::new(SdreParams::default()).unwrap();
    let impact = ImpactLqr::new(&ImpactParams::default()).unwrap();
    let adapt = AdaptParams::default();

    let mut checksum = 0.0;
    let allocations = allocations_in(|| {
        for i in 0..10_000 {
            let f = 0.006 * i as f64; // 0 .. 60 N: through every breakpoint
            let alpha = force_only.evaluate1(&[f]).unwrap();
            checksum += alpha + two_input.evaluate1(&[f, 0.002]).unwrap();
            let _ = adapt.impedance(alpha);
            let s = sdre.solve(&SdreInput {
                f_hat: f,
                xdot: -0.001,
                x: -f / 1e4,
                int_f_hat: 0.01 * f,
                int_f_ref: 0.3,
                k_t: 2000.0 * alpha,
                d_t: 200.0 + 1800.0 * alpha,
            });
            checksum += if s.solvable { s.u } else { 0.0 };
            let eta = Vector2::new(-0.004, -0.01 * i as f64);
            checksum += impact.u_pi(&eta, &Vector2::new(-0.0042, -0.01 * i as f64));
            checksum += impact.u_lqt(&eta, &Vector2::new(-0.0042, -0.01 * i as f64));
        }
    });
    assert!(checksum.is_finite());
    assert_eq!(allocations, 0, "allocated {} times", allocations);
}

/// The engine is built in fixed tables: building the paper's engines (as the controller does at
/// setup, and as a parameter change would) allocates nothing either.
#[test]
fn building_the_switching_engines_allocates_nothing() {
    let p = SwitchingParams::default();
    let mut alpha = 0.0;
    let allocations = allocations_in(|| {
        let force_only = Engine::osif_force_only(&p).unwrap();
        let two_input = Engine::osif_two_input(&p).unwrap();
        alpha = force_only.evaluate1(&[60.0]).unwrap() + two_input.evaluate1(&[0.0, 0.0]).unwrap();
    });
    assert!(alpha > 0.0);
    assert_eq!(allocations, 0, "allocated {} times", allocations);
}
