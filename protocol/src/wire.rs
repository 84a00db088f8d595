//! How the Rust types look on the wire where the two differ, so that every schema follows the
//! viewer rules (see [`crate::schema`]): a stamp as `{sec, nsec}`, a rotation as 9 row-major
//! numbers, a table of rows as one flat array with its row length.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The largest integer a JavaScript number (an IEEE double) holds exactly: 2^53 - 1. Every
/// integer on the wire stays at or below it.
pub const MAX_SAFE_INTEGER: u64 = (1 << 53) - 1;

/// A time as viewers read it (Foxglove's `time`): whole seconds and nanoseconds since the
/// epoch (or since the start of the run for a lockstep clock without an epoch).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
#[schemars(title = "time")]
pub struct Stamp {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds within the second, 0 to 999,999,999.
    #[schemars(range(max = 999_999_999))]
    pub nsec: u32,
}

impl Stamp {
    /// From ns; `None` beyond what `sec: u32` holds (the year 2106).
    pub fn from_ns(ns: u64) -> Option<Self> {
        Some(Self {
            sec: u32::try_from(ns / 1_000_000_000).ok()?,
            nsec: (ns % 1_000_000_000) as u32,
        })
    }

    /// Back to ns; `None` for a nanosecond field past a second.
    pub fn to_ns(self) -> Option<u64> {
        (self.nsec < 1_000_000_000)
            .then(|| u64::from(self.sec) * 1_000_000_000 + u64::from(self.nsec))
    }
}

/// `stamp_ns: u64` in Rust, `"stamp": {"sec", "nsec"}` on the wire.
pub(crate) mod stamp {
    use super::*;

    pub fn serialize<S: Serializer>(ns: &u64, s: S) -> Result<S::Ok, S::Error> {
        // A stamp past 2106 is clamped (it cannot come from this century's clocks).
        Stamp::from_ns(*ns)
            .unwrap_or(Stamp {
                sec: u32::MAX,
                nsec: 999_999_999,
            })
            .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        Stamp::deserialize(d)?
            .to_ns()
            .ok_or_else(|| serde::de::Error::custom("stamp.nsec must be below 1,000,000,000"))
    }
}

/// A 3x3 rotation in Rust, 9 row-major numbers on the wire.
pub(crate) mod rotation {
    use super::*;

    pub fn serialize<S: Serializer>(r: &[[f64; 3]; 3], s: S) -> Result<S::Ok, S::Error> {
        let flat: [f64; 9] = [
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        ];
        flat.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[[f64; 3]; 3], D::Error> {
        let f = <[f64; 9]>::deserialize(d)?;
        Ok([[f[0], f[1], f[2]], [f[3], f[4], f[5]], [f[6], f[7], f[8]]])
    }
}

/// Rows of 6 (`[u v w p q r]`) as one flat array.
pub(crate) fn flatten_rows(rows: &[[f64; 6]]) -> Vec<f64> {
    rows.iter().flatten().copied().collect()
}

/// One flat array of `row_len` columns back into rows of 6; an error names the field.
pub(crate) fn rows_of(field: &str, row_len: u32, flat: Vec<f64>) -> Result<Vec<[f64; 6]>, String> {
    if row_len != 6 {
        return Err(format!(
            "{field}: row_len {row_len}, expected 6 ([u v w p q r])"
        ));
    }
    if !flat.len().is_multiple_of(6) {
        return Err(format!(
            "{field}: {} numbers is not a whole number of rows of 6",
            flat.len()
        ));
    }
    Ok(flat
        .chunks_exact(6)
        .map(|c| [c[0], c[1], c[2], c[3], c[4], c[5]])
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamp_splits_and_joins() {
        let s = Stamp::from_ns(1_765_000_000_123_456_789).expect("in range");
        assert_eq!(
            s,
            Stamp {
                sec: 1_765_000_000,
                nsec: 123_456_789
            }
        );
        assert_eq!(s.to_ns(), Some(1_765_000_000_123_456_789));
        assert_eq!(Stamp::from_ns(u64::MAX), None);
        assert_eq!(
            Stamp {
                sec: 0,
                nsec: 1_000_000_000
            }
            .to_ns(),
            None
        );
    }

    #[test]
    fn rows_need_six_columns_and_whole_rows() {
        assert!(rows_of("steps", 5, vec![0.0; 10]).is_err());
        assert!(rows_of("steps", 6, vec![0.0; 7]).is_err());
        let rows = rows_of("steps", 6, (0..12).map(f64::from).collect()).expect("two rows");
        assert_eq!(rows[1], [6.0, 7.0, 8.0, 9.0, 10.0, 11.0]);
        assert_eq!(
            flatten_rows(&rows),
            (0..12).map(f64::from).collect::<Vec<_>>()
        );
    }
}
