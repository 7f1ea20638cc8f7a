//! The test set as the reference's `KittiOdometryRaw` builds it: the windows of each
//! sequence in the order the sequences are listed, pooled into one numbering, and the
//! every-N-th selection of a shard.

use std::collections::hash_map::{Entry, HashMap};
use std::path::{Path, PathBuf};

use crate::config::SensorConfig;
use crate::data::{Sequence, Window};
use crate::error::{Error, Result};

/// The environment variable the reference reads its processed root from.
pub const DATA_ROOT_ENV: &str = "PCF_DATA_PROCESSED";

/// One sequence of the test set.
#[derive(Clone, Debug)]
pub struct EvalSequence {
    /// Its name in output paths: the two-digit number (`08`) or the folder's name.
    pub name: String,
    /// The opened folder.
    pub sequence: Sequence,
}

/// One sample of the pooled test set.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EvalSample {
    /// Position in the pooled set (the reference's dataset index).
    pub index: usize,
    /// Which entry of [`EvalSet::sequences`].
    pub sequence: usize,
    /// Its frames within the sequence.
    pub window: Window,
}

impl EvalSample {
    /// The reference's `scan_idx` (its `meta` frame): the last past frame.
    pub fn frame(&self) -> usize {
        self.window.past.last().copied().unwrap_or(0)
    }
}

/// The sequences of one evaluation.
#[derive(Clone, Debug)]
pub struct EvalSet {
    /// In the order their samples are numbered.
    pub sequences: Vec<EvalSequence>,
}

/// `flag`, else `$PCF_DATA_PROCESSED` (as the reference's dataset does).
pub fn data_root(flag: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = flag {
        return Ok(p.to_path_buf());
    }
    match std::env::var_os(DATA_ROOT_ENV) {
        Some(v) if !v.is_empty() => Ok(PathBuf::from(v)),
        _ => Err(Error::Config(format!(
            "give --data-root (or set {DATA_ROOT_ENV}) for --sequences"
        ))),
    }
}

impl EvalSet {
    /// Sequences `ids` under `root`: `root/08` holding `processed/range/*.npy` (the
    /// reference's processed root) or `velodyne/*.bin` (a KITTI `sequences/` folder).
    pub fn open_root(root: &Path, ids: &[u32]) -> Result<Self> {
        if ids.is_empty() {
            return Err(Error::Config(
                "no sequences to evaluate (give --sequences or DATA_CONFIG.SPLIT.TEST)".into(),
            ));
        }
        let mut sequences = Vec::with_capacity(ids.len());
        for &id in ids {
            let name = format!("{id:02}");
            let dir = root.join(&name);
            if !dir.is_dir() {
                return Err(Error::format(
                    &dir,
                    format!("sequence {name} not found under {}", root.display()),
                ));
            }
            sequences.push(EvalSequence {
                name,
                sequence: Sequence::open(&dir)?,
            });
        }
        Ok(Self { sequences })
    }

    /// One sequence folder, named after the folder.
    pub fn single(dir: &Path) -> Result<Self> {
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .filter(|n| !n.is_empty())
            .unwrap_or_else(|| "sequence".into());
        Ok(Self {
            sequences: vec![EvalSequence {
                name,
                sequence: Sequence::open(dir)?,
            }],
        })
    }

    /// Every window of `m` past and `n` future frames, sequence by sequence, numbered
    /// `0..` across sequences (the reference's `idx_mapper`).
    pub fn samples(&self, m: usize, n: usize) -> Vec<EvalSample> {
        let mut out = Vec::new();
        for (si, s) in self.sequences.iter().enumerate() {
            for window in s.sequence.windows(m, n) {
                out.push(EvalSample {
                    index: out.len(),
                    sequence: si,
                    window,
                });
            }
        }
        out
    }

    /// Total frames.
    pub fn frames(&self) -> usize {
        self.sequences.iter().map(|s| s.sequence.len()).sum()
    }
}

/// Shard `index` of `count`: the samples whose pooled index is `index` modulo `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    /// `K`, from 0.
    pub index: usize,
    /// `N`.
    pub count: usize,
}

impl Shard {
    /// The whole set as one shard.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Whether the sample with pooled index `i` is in this shard.
    pub fn contains(&self, i: usize) -> bool {
        i % self.count == self.index
    }
}

impl std::str::FromStr for Shard {
    type Err = Error;

    /// `K/N` with `0 <= K < N` (Slurm's `$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT`).
    fn from_str(s: &str) -> Result<Self> {
        let bad = || Error::Config(format!("--shard `{s}`: expected K/N with 0 <= K < N"));
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = k.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// Frames of recent windows, so overlapping windows load each frame once.
#[derive(Default)]
pub(crate) struct FrameCache {
    frames: HashMap<(usize, usize), Vec<f32>>,
}

impl FrameCache {
    /// Appends the `[M+N, 4, H, W]` frames of `sample` to `past` and `future`.
    pub fn gather(
        &mut self,
        set: &EvalSet,
        sample: &EvalSample,
        cfg: &SensorConfig,
        past: &mut Vec<f32>,
        future: &mut Vec<f32>,
    ) -> Result<()> {
        let seq = &set.sequences[sample.sequence].sequence;
        let w = &sample.window;
        for (&i, is_past) in w
            .past
            .iter()
            .map(|i| (i, true))
            .chain(w.future.iter().map(|i| (i, false)))
        {
            let f = match self.frames.entry((sample.sequence, i)) {
                Entry::Occupied(e) => e.into_mut(),
                Entry::Vacant(e) => {
                    let frame = seq.frame(i, cfg).map_err(|err| {
                        Error::Input(format!(
                            "sample {} (sequence {}, frame {i}): {err} (--skip-invalid skips such windows)",
                            sample.index, set.sequences[sample.sequence].name
                        ))
                    })?;
                    e.insert(frame.channels)
                }
            };
            if is_past {
                past.extend_from_slice(f)
            } else {
                future.extend_from_slice(f)
            }
        }
        Ok(())
    }

    /// Forgets the frames that no sample from `next` on can use (samples are in order).
    pub fn keep_from(&mut self, next: Option<&EvalSample>) {
        match next {
            None => self.frames.clear(),
            Some(s) => {
                let first = s.window.past.first().copied().unwrap_or(0);
                self.frames
                    .retain(|&(seq, i), _| seq == s.sequence && i >= first);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_samples() {
        let shards: Vec<Shard> = (0..3).map(|k| format!("{k}/3").parse().unwrap()).collect();
        for i in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.contains(i)).count(), 1);
        }
        for bad in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}
