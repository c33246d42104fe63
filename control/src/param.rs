//! What the controller's parameter types share: the error their validators return (it names
//! the field, see [`ParamError`]) and the serde rule of their array fields.
//!
//! Every type that is a table of the daemon's config (`[controller]` = [`ControllerConfig`],
//! `[controller.joint]` = [`JointConfig`], ...) derives `Deserialize` with
//! `rename_all = "kebab-case", deny_unknown_fields, default`: the TOML keys are the Rust field
//! names in kebab case, a missing key is the type's `Default`, an unknown one is refused. A
//! field whose value comes from another key (every block's `dt`, the laws' mass, ...) is
//! `#[serde(skip)]` and set by [`ControllerConfig::resolved`] or
//! [`SafetyLimits::resolved`](crate::safety::SafetyLimits::resolved). Each type's `validate`
//! checks its own keys and reports the first failure as a [`ParamError`] naming the field.
//!
//! [`ControllerConfig`]: crate::controller::ControllerConfig
//! [`ControllerConfig::resolved`]: crate::controller::ControllerConfig::resolved
//! [`JointConfig`]: crate::joint::JointConfig

// Runs on the RT thread's setup path only, but keeps the crate's rule: no heap types,
// allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use osif_hal::{DOF, JointVector};

pub use osif_params::{
    Expected, Field, ParamError, Value, exact, non_negative, ordered, positive, strictly_ordered,
    within,
};

/// Deserializes a joint vector from an array of exactly [`DOF`] numbers (see [`exact`]).
pub fn joint_vector<'de, D: serde::Deserializer<'de>>(d: D) -> Result<JointVector, D::Error> {
    exact::<D, DOF>(d).map(|a| JointVector::from_column_slice(&a))
}

/// Each entry of `v` finite and > 0 (`field[i]` names the first that is not).
pub fn each_positive(field: Field, v: &JointVector) -> Result<(), ParamError> {
    v.iter()
        .enumerate()
        .try_for_each(|(i, x)| positive(field.at(i), *x))
}

/// Each entry of `v` finite and >= 0.
pub fn each_non_negative<'a>(
    field: Field,
    v: impl IntoIterator<Item = &'a f64>,
) -> Result<(), ParamError> {
    v.into_iter()
        .enumerate()
        .try_for_each(|(i, x)| non_negative(field.at(i), *x))
}
