//! The config's fixed-length arrays.

use core::fmt;
use serde::de::{self, SeqAccess, Visitor};

/// Deserializes an array of exactly `N` numbers, for `#[serde(deserialize_with = ...)]`: serde's
/// own `[f64; N]` stops reading after `N` entries, so with the TOML deserializer a joint vector
/// of eight numbers would pass. The error of a wrong length is "invalid length 6, expected an
/// array of 7 numbers", at the array.
pub fn exact<'de, D, const N: usize>(d: D) -> Result<[f64; N], D::Error>
where
    D: de::Deserializer<'de>,
{
    d.deserialize_seq(Exact::<N>)
}

struct Exact<const N: usize>;

/// "an array of N numbers".
struct Length(usize);

impl de::Expected for Length {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "an array of {} numbers", self.0)
    }
}

impl<'de, const N: usize> Visitor<'de> for Exact<N> {
    type Value = [f64; N];

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a sequence")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f64; N], A::Error> {
        let mut out = [0.0; N];
        let mut len = 0;
        // Every entry is read (and must be a number), so the error names the real length.
        while let Some(v) = seq.next_element::<f64>()? {
            if let Some(slot) = out.get_mut(len) {
                *slot = v;
            }
            len += 1;
        }
        if len == N {
            Ok(out)
        } else {
            Err(de::Error::invalid_length(len, &Length(N)))
        }
    }
}
