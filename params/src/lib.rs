//! # osif-params: the parameter vocabulary the controller and the wire share
//!
//! Three things that `osif-control` (pure maths, std, nalgebra) and `osif-msgs` (`no_std` wire
//! types, iceoryx2) both need, so they live below both: neither may depend on the other (the
//! controller must not pull in iceoryx2; the wire types and every client must not pull in the
//! controller's maths).
//!
//! * [`TaskLimits`]: the accepted ranges of task parameters and the defaults inside them, the
//!   `[tasks]` table of `osifd.toml`. The controller's task validation, the daemon's config and
//!   the wire validators of `osif-msgs` all take this one type.
//! * [`ParamError`]: what a parameter check reports: which field (by its Rust name, which is
//!   the config key in snake case), its value and the expected it broke. The daemon turns it into
//!   the TOML key and line without a table of its own.
//! * With feature `serde`: [`exact`], the config's expected for fixed-length arrays (exactly `N`
//!   numbers), and the TOML form of [`TaskLimits`].
//!
//! No allocation, no panic; everything here is plain values.

#![no_std]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
#![deny(missing_docs)]

mod error;
mod task_limits;

#[cfg(feature = "serde")]
mod array;

#[cfg(feature = "serde")]
pub use array::exact;
pub use error::{
    Expected, Field, ParamError, Value, non_negative, ordered, positive, strictly_ordered, within,
};
pub use task_limits::TaskLimits;
