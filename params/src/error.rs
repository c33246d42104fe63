//! What a parameter check reports, and the checks every parameter type uses.
//!
//! A check names the field by its Rust name (`d_min`, `kp` with an index) and, once a container
//! adds it, the sub-table (`adapt`). The config's keys are exactly these names in kebab case
//! (serde's `rename_all = "kebab-case"` on every parameter type), so the daemon finds the key
//! and its line from a [`ParamError`] alone.
//!
//! Every comparison is written so that NaN fails it.

use core::fmt;

/// A parameter: `table.name[index]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// The sub-table the parameter is in (`"adapt"`), or `""` for the checked type's own.
    pub table: &'static str,
    /// The field's Rust name (`"d_min"`).
    pub name: &'static str,
    /// The entry of an array parameter.
    pub index: Option<u16>,
}

impl Field {
    /// A field of the checked type itself.
    pub const fn new(name: &'static str) -> Self {
        Self {
            table: "",
            name,
            index: None,
        }
    }

    /// Entry `i` of this array parameter (the config's arrays are short: an index beyond
    /// `u16` saturates).
    pub const fn at(self, i: usize) -> Self {
        let i = if i > u16::MAX as usize {
            u16::MAX
        } else {
            i as u16
        };
        Self {
            index: Some(i),
            ..self
        }
    }

    /// This field as seen from the type that holds its table in the field `table` (a field
    /// already placed in a sub-table keeps it).
    pub const fn in_table(self, table: &'static str) -> Self {
        if self.table.is_empty() {
            Self { table, ..self }
        } else {
            self
        }
    }
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.table.is_empty() {
            write!(f, "{}.", self.table)?;
        }
        f.write_str(self.name)?;
        if let Some(i) = self.index {
            write!(f, "[{i}]")?;
        }
        Ok(())
    }
}

/// A parameter's value as reported.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A number (integers too: they print the same).
    Number(f64),
    /// A `[min, max]` range.
    Range([f64; 2]),
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Number(v) => write!(f, "{v}"),
            Self::Range([lo, hi]) => write!(f, "[{lo}, {hi}]"),
        }
    }
}

/// What a value must be. `Display` is the config's wording ("a finite number > 0").
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Expected {
    /// Finite and > 0.
    Positive,
    /// Finite and >= 0.
    NonNegative,
    /// Finite and in `[lo, hi]`.
    Within(f64, f64),
    /// An integer in `[lo, hi]`.
    Integer(u64, u64),
    /// Below a bound that another parameter sets: `name < bound unit`.
    Below {
        /// The quantity (`K_o`).
        name: &'static str,
        /// The bound.
        bound: f64,
        /// Its unit and why (`1/s (K_o dt < 2, else unstable)`).
        unit: &'static str,
    },
    /// Finite and within the range of another parameter of the same table (a default inside
    /// its range).
    InRangeOf {
        /// The range's parameter.
        name: &'static str,
        /// Its value.
        range: [f64; 2],
    },
    /// Said in words (in the config's spelling of the keys it mentions).
    Text(&'static str),
}

impl fmt::Display for Expected {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Positive => f.write_str("a finite number > 0"),
            Self::NonNegative => f.write_str("a finite number >= 0"),
            Self::Within(lo, hi) => write!(f, "a number in [{lo}, {hi}]"),
            Self::Integer(lo, hi) => write!(f, "an integer in [{lo}, {hi}]"),
            Self::Below { name, bound, unit } => write!(f, "{name} < {bound} {unit}"),
            Self::InRangeOf {
                name,
                range: [lo, hi],
            } => write!(f, "a number within {name} = [{lo}, {hi}]"),
            Self::Text(t) => f.write_str(t),
        }
    }
}

/// Why a parameter was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamError {
    /// `field` = `value` is not what is `expected`.
    Value {
        /// The parameter.
        field: Field,
        /// Its value.
        value: Value,
        /// What it must be.
        expected: Expected,
    },
    /// Two parameters of one table out of order: `lo <= hi` must hold (`lo < hi` if
    /// `strict`), both finite. Which of the two is wrong is the user's to say; the daemon blames
    /// the one the file sets.
    Order {
        /// The lower bound.
        lo: Field,
        /// Its value.
        lo_value: f64,
        /// The upper bound.
        hi: Field,
        /// Its value.
        hi_value: f64,
        /// `<` instead of `<=`.
        strict: bool,
    },
}

impl ParamError {
    /// A refused number.
    pub const fn number(field: Field, value: f64, expected: Expected) -> Self {
        Self::Value {
            field,
            value: Value::Number(value),
            expected,
        }
    }

    /// The parameter to blame: the refused one, or the upper bound of an order.
    pub const fn field(&self) -> Field {
        match self {
            Self::Value { field, .. } => *field,
            Self::Order { hi, .. } => *hi,
        }
    }

    /// The error as seen from the type that holds the checked table in its field `table`.
    pub const fn in_table(self, table: &'static str) -> Self {
        match self {
            Self::Value {
                field,
                value,
                expected,
            } => Self::Value {
                field: field.in_table(table),
                value,
                expected,
            },
            Self::Order {
                lo,
                lo_value,
                hi,
                hi_value,
                strict,
            } => Self::Order {
                lo: lo.in_table(table),
                lo_value,
                hi: hi.in_table(table),
                hi_value,
                strict,
            },
        }
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Value {
                field,
                value,
                expected,
            } => write!(f, "`{field}` = {value}: expected {expected}"),
            Self::Order {
                lo,
                lo_value,
                hi,
                hi_value,
                strict,
            } => {
                let op = if *strict { ">" } else { ">=" };
                write!(
                    f,
                    "`{hi}` = {hi_value}: expected a finite number {op} `{lo}` = {lo_value}"
                )
            }
        }
    }
}

impl core::error::Error for ParamError {}

/// `v` finite and > 0.
pub fn positive(field: Field, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ParamError::number(field, v, Expected::Positive))
    }
}

/// `v` finite and >= 0.
pub fn non_negative(field: Field, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ParamError::number(field, v, Expected::NonNegative))
    }
}

/// `v` finite and in `[lo, hi]`.
pub fn within(field: Field, v: f64, lo: f64, hi: f64) -> Result<(), ParamError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ParamError::number(field, v, Expected::Within(lo, hi)))
    }
}

/// `lo <= hi`, both finite.
pub fn ordered(lo: (Field, f64), hi: (Field, f64)) -> Result<(), ParamError> {
    order(lo, hi, false)
}

/// `lo < hi`, both finite.
pub fn strictly_ordered(lo: (Field, f64), hi: (Field, f64)) -> Result<(), ParamError> {
    order(lo, hi, true)
}

fn order(
    (lo, lo_value): (Field, f64),
    (hi, hi_value): (Field, f64),
    strict: bool,
) -> Result<(), ParamError> {
    let holds = lo_value.is_finite()
        && hi_value.is_finite()
        && if strict {
            lo_value < hi_value
        } else {
            lo_value <= hi_value
        };
    if holds {
        Ok(())
    } else {
        Err(ParamError::Order {
            lo,
            lo_value,
            hi,
            hi_value,
            strict,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_fails_every_check() {
        let f = Field::new("x");
        assert!(positive(f, f64::NAN).is_err());
        assert!(non_negative(f, f64::NAN).is_err());
        assert!(within(f, f64::NAN, 0.0, 1.0).is_err());
        assert!(ordered((f, f64::NAN), (f, 1.0)).is_err());
        assert!(strictly_ordered((f, 0.0), (f, f64::NAN)).is_err());
    }

    #[test]
    fn a_field_is_placed_in_its_table_once() {
        let f = Field::new("kp").at(3).in_table("joint");
        assert_eq!(f.in_table("other"), f);
        let e = ParamError::number(f, -1.0, Expected::NonNegative);
        extern crate std;
        use std::string::ToString;
        assert_eq!(
            e.to_string(),
            "`joint.kp[3]` = -1: expected a finite number >= 0"
        );
    }
}
