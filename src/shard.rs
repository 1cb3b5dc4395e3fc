//! Sharding: which part of a list of independent work items (labels to evaluate, objects to
//! train) one process takes, so that N processes — a Slurm job array, Kubernetes Indexed Jobs —
//! cover the list exactly once between them. A shard is `I/N` (0-based `I`), or `slurm`: the
//! index and count of the Slurm array task this process runs as.

use serde::{Deserialize, Serialize};

/// How the items are dealt to the shards.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum ShardOrder {
    /// Shard `i` of `N` takes items `⌊i·n/N⌋ .. ⌊(i+1)·n/N⌋` (one block each).
    Contiguous,
    /// Shard `i` of `N` takes items `i, i+N, i+2N, …` (balances cost that varies along the
    /// list, e.g. labels sorted by object).
    Strided,
}

/// One shard of `count`: its 0-based `index` and how items are dealt.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 0-based shard index, below `count`.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
    /// How items are dealt.
    pub order: ShardOrder,
}

impl ShardOrder {
    /// The order's name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Contiguous => "contiguous",
            Self::Strided => "strided",
        }
    }
}

impl Shard {
    /// Parses `--shard`: `I/N` (0 ≤ I < N) or `slurm` (from the Slurm array variables read by
    /// `var`, normally `std::env::var`).
    pub fn parse(
        spec: &str,
        order: ShardOrder,
        var: impl Fn(&str) -> Option<String>,
    ) -> anyhow::Result<Self> {
        let (index, count) = if spec == "slurm" {
            slurm_task(var)?
        } else {
            let (i, n) = spec.split_once('/').ok_or_else(|| {
                anyhow::anyhow!(
                    "--shard: expected I/N (e.g. 0/4: the first of four shards) or `slurm`, got {spec:?}"
                )
            })?;
            let parse = |s: &str, what: &str| {
                s.trim().parse::<usize>().map_err(|_| {
                    anyhow::anyhow!("--shard {spec}: the {what} must be a whole number, got {s:?}")
                })
            };
            (parse(i, "index")?, parse(n, "count")?)
        };
        anyhow::ensure!(
            count >= 1,
            "--shard {spec}: the shard count must be at least 1"
        );
        anyhow::ensure!(
            index < count,
            "--shard {spec}: the index is 0-based and must be below the count {count}, got {index}"
        );
        Ok(Self {
            index,
            count,
            order,
        })
    }

    /// The positions (0-based, ascending) of this shard's items among `n` items.
    pub fn select(&self, n: usize) -> Vec<usize> {
        match self.order {
            ShardOrder::Contiguous => {
                // In u128: index · n cannot overflow whatever the count (up to 2⁶⁴ shards).
                let at = |i: usize| (i as u128 * n as u128 / self.count as u128) as usize;
                (at(self.index)..at(self.index + 1)).collect()
            }
            ShardOrder::Strided => (self.index..n).step_by(self.count).collect(),
        }
    }
}

/// The Slurm array task this process runs as: (index from 0, count), from
/// `SLURM_ARRAY_TASK_ID`, `SLURM_ARRAY_TASK_MIN` and `SLURM_ARRAY_TASK_COUNT`. Arrays with a
/// step other than 1 are refused (their ids would leave holes among the shards).
fn slurm_task(var: impl Fn(&str) -> Option<String>) -> anyhow::Result<(usize, usize)> {
    let get = |name: &str| -> anyhow::Result<usize> {
        let v = var(name).ok_or_else(|| {
            anyhow::anyhow!(
                "--shard slurm: {name} is not set (run inside a Slurm job array, `sbatch --array=0-N`, or give --shard I/N)"
            )
        })?;
        v.trim()
            .parse()
            .map_err(|_| anyhow::anyhow!("--shard slurm: {name}={v:?} is not a whole number"))
    };
    if let Some(step) = var("SLURM_ARRAY_TASK_STEP") {
        anyhow::ensure!(
            step.trim() == "1",
            "--shard slurm: the array's step is {step} (SLURM_ARRAY_TASK_STEP); use a step of 1, e.g. --array=0-7"
        );
    }
    let id = get("SLURM_ARRAY_TASK_ID")?;
    let min = get("SLURM_ARRAY_TASK_MIN")?;
    let count = get("SLURM_ARRAY_TASK_COUNT")?;
    anyhow::ensure!(
        id >= min,
        "--shard slurm: SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}"
    );
    Ok((id - min, count))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn none(_: &str) -> Option<String> {
        None
    }

    #[test]
    fn contiguous_and_strided_shards_cover_every_item_once() {
        for order in [ShardOrder::Contiguous, ShardOrder::Strided] {
            for n in [0, 1, 5, 24, 25] {
                for count in [1, 2, 4, 7, 30] {
                    let mut all: Vec<usize> = (0..count)
                        .flat_map(|index| {
                            Shard {
                                index,
                                count,
                                order,
                            }
                            .select(n)
                        })
                        .collect();
                    all.sort();
                    assert_eq!(
                        all,
                        (0..n).collect::<Vec<_>>(),
                        "{order:?} n {n} count {count}"
                    );
                }
            }
        }
    }

    #[test]
    fn shards_split_ten_items_as_computed_by_hand() {
        let s = |index, order| Shard {
            index,
            count: 4,
            order,
        };
        assert_eq!(s(0, ShardOrder::Contiguous).select(10), vec![0, 1]);
        assert_eq!(s(1, ShardOrder::Contiguous).select(10), vec![2, 3, 4]);
        assert_eq!(s(3, ShardOrder::Contiguous).select(10), vec![7, 8, 9]);
        assert_eq!(s(1, ShardOrder::Strided).select(10), vec![1, 5, 9]);
        assert_eq!(s(3, ShardOrder::Strided).select(10), vec![3, 7]);
    }

    #[test]
    fn huge_shard_counts_select_what_the_arithmetic_says() {
        let count = usize::MAX;
        let s = |index| Shard {
            index,
            count,
            order: ShardOrder::Contiguous,
        };
        // Of 8 items over 2⁶⁴ − 1 shards, the last holds the last item and the first none.
        assert_eq!(s(count - 1).select(8), vec![7]);
        assert!(s(0).select(8).is_empty());
        assert!(s(count / 2).select(8).len() <= 1);
    }

    #[test]
    fn shard_specs_parse_or_name_the_problem() {
        let s = Shard::parse("2/4", ShardOrder::Contiguous, none).unwrap();
        assert_eq!((s.index, s.count), (2, 4));
        for (bad, says) in [
            ("4/4", "below the count"),
            ("1/0", "at least 1"),
            ("a/4", "index must be a whole number"),
            ("3", "expected I/N"),
            ("slurm", "SLURM_ARRAY_TASK_ID is not set"),
        ] {
            let e = Shard::parse(bad, ShardOrder::Contiguous, none)
                .unwrap_err()
                .to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn the_slurm_shard_is_the_array_task_counted_from_the_arrays_first_id() {
        let vars = |step: &'static str| {
            move |name: &str| {
                match name {
                    "SLURM_ARRAY_TASK_ID" => Some("5"),
                    "SLURM_ARRAY_TASK_MIN" => Some("3"),
                    "SLURM_ARRAY_TASK_COUNT" => Some("4"),
                    "SLURM_ARRAY_TASK_STEP" => Some(step),
                    _ => None,
                }
                .map(String::from)
            }
        };
        let s = Shard::parse("slurm", ShardOrder::Strided, vars("1")).unwrap();
        assert_eq!((s.index, s.count, s.order), (2, 4, ShardOrder::Strided));
        let e = Shard::parse("slurm", ShardOrder::Strided, vars("2")).unwrap_err();
        assert!(e.to_string().contains("step"), "{e}");
    }
}
