//! The hostile task-parameter block of the property tests, shared by osif-msgs' own
//! (`tests/hostile.rs`) and the daemon's (`daemon/tests/hostile_commands.rs`, through `#[path]`),
//! each with its own hostile numbers.

use osif_msgs::TaskParamsV2;
use proptest::prelude::*;

/// A `TaskParamsV2` with every number from `number`: mostly a valid direction (so the other
/// fields are reached), a clearance and a stiffest surface mostly at their defaults, frame
/// codes mostly known.
pub fn hostile_params(number: impl Fn() -> BoxedStrategy<f64>) -> BoxedStrategy<TaskParamsV2> {
    (
        prop::array::uniform6(number()),
        prop_oneof![
            3 => Just(TaskParamsV2::BASE_DOWN),
            1 => Just([1.0, 0.0, 0.0]),
            1 => prop::array::uniform3(number()),
        ],
        prop_oneof![3 => Just(0.0), 1 => number()],
        prop_oneof![4 => 0u32..=1, 1 => any::<u32>()],
        // The stiffest expected surface: mostly the default, its edges, or anything.
        prop_oneof![
            3 => Just(0u32),
            1 => prop::sample::select(vec![99u32, 100, 50_000, 10_000_000, 10_000_001]),
            1 => any::<u32>(),
        ],
    )
        .prop_map(
            |(p, direction, clear_m, direction_frame, k_e_max_n_per_m)| TaskParamsV2 {
                f_imp_max: p[0],
                f_ref: p[1],
                hold_s: p[2],
                max_travel_m: p[3],
                timeout_s: p[4],
                depth_m: p[5],
                direction,
                clear_m,
                direction_frame,
                k_e_max_n_per_m,
            },
        )
        .boxed()
}
