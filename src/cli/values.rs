//! Typed values of the command line. Each parser returns a sentence that clap prints after
//! "invalid value 'TEXT' for '--option <NAME>':", so every parse error names its option, and
//! clap exits 2 as for every usage error.

use std::str::FromStr;

use gaitlab_sim::hybrid::Push;

/// A whole number in `min..=max`: `-1` or `1e3` is refused with the range in the message.
pub fn whole<T>(min: u64, max: u64) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync
where
    T: TryFrom<u64>,
{
    move |text: &str| {
        let value: i128 = text
            .trim()
            .parse()
            .map_err(|_| format!("`{text}` is not a whole number"))?;
        if value < i128::from(min) || value > i128::from(max) {
            return Err(format!("{value} is out of range {min}..={max}"));
        }
        T::try_from(value as u64).map_err(|_| format!("{value} is out of range {min}..={max}"))
    }
}

/// A finite number (no `inf`, no `NaN`).
pub fn finite(text: &str) -> Result<f64, String> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("`{text}` is not a finite number"))
}

/// A finite number > 0.
pub fn positive(text: &str) -> Result<f64, String> {
    let v = finite(text)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is out of range: expected a finite number > 0"))
    }
}

/// A hip impulse `TIME:PX:PZ` (s, N·s, N·s), TIME ≥ 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HipPush(pub Push);

impl FromStr for HipPush {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || "expected TIME:PX:PZ, three finite numbers with TIME ≥ 0".to_string();
        let v = text
            .split(':')
            .map(finite)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| bad())?;
        match v[..] {
            [time, px, pz] if time >= 0.0 => Ok(HipPush(Push {
                time,
                impulse: [px, pz],
            })),
            _ => Err(bad()),
        }
    }
}

/// Shard `K/N` of a batch, 1 ≤ K ≤ N: the tasks with task mod N = K − 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl Default for Shard {
    /// The whole batch.
    fn default() -> Self {
        Shard { k: 1, n: 1 }
    }
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || "expected K/N, whole numbers with 1 ≤ K ≤ N".to_string();
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let k: usize = k.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        if k == 0 || k > n {
            return Err(format!("{k}/{n} is out of range: expected 1 ≤ K ≤ N"));
        }
        Ok(Shard { k, n })
    }
}

/// The most members `--speeds` may ask for.
pub const MAX_SPEEDS: usize = 1000;

/// Speeds `A:B:STEP` (m/s): A, A + STEP, …, B inclusive, 0 < A ≤ B, STEP > 0, at most
/// [`MAX_SPEEDS`] members, each rounded to µm/s so that member names are clean.
#[derive(Clone, Debug, PartialEq)]
pub struct SpeedRange(pub Vec<f64>);

impl FromStr for SpeedRange {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || "expected A:B:STEP with 0 < A ≤ B and STEP > 0 (m/s)".to_string();
        let v = text
            .split(':')
            .map(finite)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| bad())?;
        let [a, b, step] = v[..] else {
            return Err(bad());
        };
        if !(a > 0.0 && b >= a && step > 0.0) {
            return Err(bad());
        }
        // Counted in f64 first: a tiny STEP gives a count no integer holds (or +∞).
        let count = ((b - a) / step + 1e-9).floor() + 1.0;
        if count > MAX_SPEEDS as f64 {
            return Err(format!("{count:.3e} members, at most {MAX_SPEEDS}"));
        }
        Ok(SpeedRange(
            (0..count as usize)
                .map(|k| ((a + k as f64 * step) * 1e6).round() / 1e6)
                .collect(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_numbers_say_out_of_range() {
        let steps = whole::<usize>(1, 10);
        assert_eq!(steps("3"), Ok(3));
        assert!(steps("-1").unwrap_err().contains("out of range"));
        assert!(steps("0").unwrap_err().contains("out of range"));
        assert!(steps("11").unwrap_err().contains("out of range"));
        assert!(steps("x").unwrap_err().contains("not a whole number"));
        let seed = whole::<u64>(0, u64::MAX);
        assert_eq!(seed("18446744073709551615"), Ok(u64::MAX));
        assert!(seed("18446744073709551616")
            .unwrap_err()
            .contains("out of range"));
    }

    #[test]
    fn pushes_shards_and_speeds_parse() {
        let p: HipPush = "0.1:5:-2".parse().unwrap();
        assert_eq!((p.0.time, p.0.impulse), (0.1, [5.0, -2.0]));
        for bad in ["0.1:5", "-1:0:0", "0:nan:0", "a:b:c"] {
            assert!(bad.parse::<HipPush>().is_err(), "{bad}");
        }
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { k: 2, n: 3 }));
        for bad in ["0/2", "3/2", "1", "a/b"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let s: SpeedRange = "0.15:0.25:0.05".parse().unwrap();
        assert_eq!(s.0, vec![0.15, 0.2, 0.25]);
        assert!("0.1:0.5:1e-300"
            .parse::<SpeedRange>()
            .unwrap_err()
            .contains("at most 1000"));
    }
}
