//! Fixed-length number arrays that refuse extra entries.
//!
//! `serde`'s `[f64; N]` reads the first `N` entries and leaves the check for more to the
//! deserializer, and the `toml` deserializer drops them silently: `size_m = [0.5, 0.5, 0.4, 9]`
//! would run as a 0.5 x 0.5 x 0.4 box. Fields that hold such arrays deserialize through these
//! functions (`#[serde(deserialize_with = "...")]`), which report
//! "invalid length 4, expected an array of 3 numbers" against the key.

use std::fmt;

use serde::de::{Deserialize, Deserializer, Error, IgnoredAny, SeqAccess, Visitor};

struct Exact<const N: usize>;

impl<'de, const N: usize> Visitor<'de> for Exact<N> {
    type Value = [f64; N];

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "an array of {N} numbers")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f64; N], A::Error> {
        let mut out = [0.0; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = seq
                .next_element()?
                .ok_or_else(|| A::Error::invalid_length(i, &self))?;
        }
        let mut len = N;
        while seq.next_element::<IgnoredAny>()?.is_some() {
            len += 1;
        }
        if len > N {
            return Err(A::Error::invalid_length(len, &self));
        }
        Ok(out)
    }
}

/// `[f64; N]` with exactly `N` entries.
struct ExactArray<const N: usize>([f64; N]);

impl<'de, const N: usize> Deserialize<'de> for ExactArray<N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_seq(Exact::<N>).map(ExactArray)
    }
}

/// An array of exactly `N` numbers.
pub(crate) fn array<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    d.deserialize_seq(Exact::<N>)
}

/// An optional array of exactly `N` numbers (use with `#[serde(default)]`).
pub(crate) fn optional<'de, D: Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<Option<[f64; N]>, D::Error> {
    Ok(Option::<ExactArray<N>>::deserialize(d)?.map(|a| a.0))
}

/// A list of arrays of exactly `N` numbers each.
pub(crate) fn list<'de, D: Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<Vec<[f64; N]>, D::Error> {
    Ok(Vec::<ExactArray<N>>::deserialize(d)?
        .into_iter()
        .map(|a| a.0)
        .collect())
}
