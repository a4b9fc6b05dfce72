//! Sharding: which frames of a batch one process renders.
//!
//! Takes: the `--shard` argument (`I/N`, `auto` or `auto/N`) and the process environment.
//! Produces: a [`Shard`] `I of N`; shard I renders the frames whose position in the batch's
//! frame list is ≡ I (mod N). Interleaving, not blocks: frames next to each other in the
//! list are usually the same job (same scene, size and cost), so every shard gets an equal
//! share of every job and the shards finish at about the same time; the list itself is fixed
//! by the job file alone, so the subset of a shard does not depend on anything else.
//!
//! `auto` reads the index (and count) that job-array schedulers set: Slurm's
//! `SLURM_ARRAY_TASK_ID` and `SLURM_ARRAY_TASK_COUNT` (an `--array=1-8` or `0-30:2` range is
//! mapped to 0..N through `SLURM_ARRAY_TASK_MIN` and `SLURM_ARRAY_TASK_STEP`), or
//! Kubernetes' `JOB_COMPLETION_INDEX` (an Indexed Job), whose count is not in the
//! environment and is given as `auto/N`.

use crate::error::{Error, Result};

/// Shard `index` of `count` (0 ≤ index < count).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// The whole batch.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Does this shard render the frame at position `i` of the batch's list?
    pub fn owns(&self, i: usize) -> bool {
        i % self.count as usize == self.index as usize
    }

    /// `I/N` as written in the progress line and in the journal's file name.
    pub fn label(&self) -> String {
        format!("{}/{}", self.index, self.count)
    }

    /// Parse `--shard`; `var` reads the environment (a parameter, for tests).
    pub fn parse(arg: &str, var: impl Fn(&str) -> Option<String>) -> Result<Shard> {
        let bad = |msg: String| Error::invalid(format!("--shard {arg}: {msg}"));
        let number = |what: &str, s: &str| -> Result<u32> {
            s.trim().parse::<u32>().map_err(|_| {
                bad(format!(
                    "{what} '{s}' is not a whole number (use I/N, auto or auto/N)"
                ))
            })
        };
        let (index_part, count_part) = match arg.split_once('/') {
            Some((i, n)) => (i.trim(), Some(n)),
            None => (arg.trim(), None),
        };
        let given_count = count_part.map(|n| number("count", n)).transpose()?;
        let (index, count) = if index_part == "auto" {
            let (i, n) = from_environment(&var).map_err(bad)?;
            match (given_count, n) {
                (Some(g), _) => (i, g),
                (None, Some(n)) => (i, n),
                (None, None) => {
                    return Err(bad(
                        "JOB_COMPLETION_INDEX gives the index but not the count: use --shard auto/N"
                            .into(),
                    ));
                }
            }
        } else {
            let Some(n) = given_count else {
                return Err(bad("expected I/N (e.g. 0/4), auto or auto/N".into()));
            };
            (number("index", index_part)?, n)
        };
        if count == 0 {
            return Err(bad("the shard count N must be at least 1".into()));
        }
        if index >= count {
            return Err(bad(format!(
                "shard index {index} must be less than the count {count} (shards are 0..{})",
                count - 1
            )));
        }
        Ok(Shard { index, count })
    }
}

/// (index, count if known) from the job-array variables.
fn from_environment(
    var: &impl Fn(&str) -> Option<String>,
) -> std::result::Result<(u32, Option<u32>), String> {
    let num = |name: &str| -> std::result::Result<Option<i64>, String> {
        match var(name) {
            None => Ok(None),
            Some(v) => v
                .trim()
                .parse::<i64>()
                .map(Some)
                .map_err(|_| format!("{name}={v} is not a whole number")),
        }
    };
    if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
        if id < min || (id - min) % step != 0 {
            return Err(format!(
                "SLURM_ARRAY_TASK_ID={id} is not in the array {min}, {}, ... (SLURM_ARRAY_TASK_MIN, _STEP)",
                min + step
            ));
        }
        let index = u32::try_from((id - min) / step).map_err(|_| "array index too large")?;
        let count = num("SLURM_ARRAY_TASK_COUNT")?
            .map(|c| {
                u32::try_from(c).map_err(|_| format!("SLURM_ARRAY_TASK_COUNT={c} is out of range"))
            })
            .transpose()?;
        return Ok((index, count));
    }
    if let Some(i) = num("JOB_COMPLETION_INDEX")? {
        let index =
            u32::try_from(i).map_err(|_| format!("JOB_COMPLETION_INDEX={i} is out of range"))?;
        return Ok((index, None));
    }
    Err("auto: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn explicit_and_from_schedulers() {
        let none = env(&[]);
        assert_eq!(
            Shard::parse("2/5", &none).unwrap(),
            Shard { index: 2, count: 5 }
        );
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            Shard::parse("auto", &slurm).unwrap(),
            Shard { index: 3, count: 4 }
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "3")]);
        assert_eq!(
            Shard::parse("auto/8", &k8s).unwrap(),
            Shard { index: 3, count: 8 }
        );
        for (arg, vars, needle) in [
            ("0/0", &none, "at least 1"),
            ("4/4", &none, "less than the count 4"),
            ("x/4", &none, "not a whole number"),
            ("3", &none, "expected I/N"),
            ("auto", &none, "neither"),
            ("auto", &k8s, "auto/N"),
        ] {
            let e = Shard::parse(arg, vars).unwrap_err().to_string();
            assert!(e.contains(needle) && e.starts_with("--shard"), "{arg}: {e}");
        }
        let s = Shard { index: 1, count: 3 };
        let owned: Vec<usize> = (0..8).filter(|&i| s.owns(i)).collect();
        assert_eq!(owned, [1, 4, 7]);
    }
}
