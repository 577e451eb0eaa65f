//! Shards: disjoint parts of a plan for the tasks of a cluster job array.
//!
//! The plan's runs are cut into parts of `chunk_runs` rows (the Parquet
//! parts); shard K of N (1-based) takes the contiguous parts
//! `⌊(K−1)·P/N⌋ .. ⌊K·P/N⌋`. The cut depends only on the plan, the chunk
//! size and N, so every task computes the same split.

use std::fmt;
use std::ops::Range;

/// Shard K of N, K from 1 to N.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// K, 1-based.
    pub index: u64,
    /// N.
    pub count: u64,
}

impl Shard {
    /// The whole plan.
    pub const WHOLE: Shard = Shard { index: 1, count: 1 };

    /// Parse `K/N` (1 ≤ K ≤ N).
    pub fn parse(text: &str) -> Result<Shard, String> {
        let bad = || format!("--shard {text}: expected K/N with 1 <= K <= N, e.g. 2/8");
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let index: u64 = k.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if index == 0 || count == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The shard chosen by a scheduler's environment, if any:
    /// `SLURM_ARRAY_TASK_ID` (relative to `SLURM_ARRAY_TASK_MIN`) with
    /// `SLURM_ARRAY_TASK_COUNT`, or Kubernetes' 0-based
    /// `JOB_COMPLETION_INDEX` with the count from `shards` (or
    /// `DRIVESWEEP_SHARDS`).
    pub fn from_env(
        get: impl Fn(&str) -> Option<String>,
        shards: Option<u64>,
    ) -> Result<Option<Shard>, String> {
        let num = |name: &str| -> Result<Option<u64>, String> {
            match get(name) {
                None => Ok(None),
                Some(v) => v
                    .trim()
                    .parse()
                    .map(Some)
                    .map_err(|_| format!("{name}={v}: expected a whole number")),
            }
        };
        if let Some(task) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let count = match shards {
                Some(n) => n,
                None => num("SLURM_ARRAY_TASK_COUNT")?.ok_or(
                    "SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not; pass --shards N",
                )?,
            };
            let index = task
                .checked_sub(min)
                .ok_or("SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN")?
                + 1;
            return Self::checked(index, count, "SLURM_ARRAY_TASK_ID").map(Some);
        }
        if let Some(index0) = num("JOB_COMPLETION_INDEX")? {
            let count = match shards {
                Some(n) => n,
                None => num("DRIVESWEEP_SHARDS")?.ok_or(
                    "JOB_COMPLETION_INDEX is set: give the number of shards with --shards N or DRIVESWEEP_SHARDS",
                )?,
            };
            return Self::checked(index0 + 1, count, "JOB_COMPLETION_INDEX").map(Some);
        }
        Ok(None)
    }

    fn checked(index: u64, count: u64, source: &str) -> Result<Shard, String> {
        if count == 0 || index == 0 || index > count {
            return Err(format!("{source}: shard {index} of {count} does not exist"));
        }
        Ok(Shard { index, count })
    }

    /// The parts of this shard, of `parts` in the plan.
    pub fn parts(&self, parts: u64) -> Range<u64> {
        let cut = |k: u64| ((u128::from(k) * u128::from(parts)) / u128::from(self.count)) as u64;
        cut(self.index - 1)..cut(self.index)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Number of parts of `chunk` runs in a plan of `runs`.
pub fn part_count(runs: u64, chunk: u64) -> u64 {
    runs.div_ceil(chunk)
}

/// The run ids of part `index`.
pub fn part_runs(index: u64, runs: u64, chunk: u64) -> Range<u64> {
    let start = index * chunk;
    start..(start + chunk).min(runs)
}

/// The run ids of the parts `parts` (a shard's).
pub fn parts_runs(parts: Range<u64>, runs: u64, chunk: u64) -> Range<u64> {
    let start = parts.start * chunk;
    if parts.is_empty() {
        start..start
    } else {
        start..part_runs(parts.end - 1, runs, chunk).end
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_every_part_once() {
        for parts in [0, 1, 5, 17, 1000] {
            for count in 1..=9 {
                let mut next = 0;
                for index in 1..=count {
                    let r = Shard { index, count }.parts(parts);
                    assert_eq!(r.start, next);
                    next = r.end;
                }
                assert_eq!(next, parts);
            }
        }
    }

    #[test]
    fn shard_text_and_environment() {
        assert_eq!(Shard::parse("2/8").unwrap(), Shard { index: 2, count: 8 });
        for bad in ["0/3", "4/3", "x/3", "3", "1/0"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                pairs
                    .iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            Shard::from_env(slurm, None).unwrap(),
            Some(Shard { index: 4, count: 4 })
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "0")]);
        assert_eq!(
            Shard::from_env(k8s, Some(5)).unwrap(),
            Some(Shard { index: 1, count: 5 })
        );
        assert!(Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "0")]), None).is_err());
        assert_eq!(Shard::from_env(env(&[]), None).unwrap(), None);
        assert_eq!(part_runs(2, 2500, 1024), 2048..2500);
        assert_eq!(part_count(2500, 1024), 3);
    }
}
