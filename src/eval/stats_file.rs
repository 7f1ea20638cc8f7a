//! The reference's `stats_<time>.yml` (written by its `on_test_epoch_end`): per step the
//! mean, std (Bessel) and quantiles 0.25 / 0.5 / 0.75 of the per-sample Chamfer
//! distances, and those distances. A shard's file carries, under the extra key
//! `atppnet`, every sample's metrics, so [`merge_shards`] can pool shards into exactly
//! one run's statistics.

use std::path::{Path, PathBuf};

use crate::data::atomic_write;
use crate::error::{Error, Result};
use crate::metrics::{mean, quantile_linear, std_sample};

use super::dataset::Shard;
use super::pose_error::{summarize_pose, WindowPoseErrors};
use super::run::SampleResult;
use super::yaml_out::Yaml;

/// The four keys of the reference's stats file.
#[derive(Clone, Debug, PartialEq)]
pub struct RunStats {
    /// Mean Chamfer distance per step.
    pub mean: Vec<f64>,
    /// Standard deviation (Bessel's correction) per step.
    pub std: Vec<f64>,
    /// `[3][steps]`: quantiles 0.25, 0.5, 0.75 per step (`torch.quantile(cd, q, dim=1)`).
    pub quantile: Vec<Vec<f64>>,
    /// `[steps][samples]`: every sample's Chamfer distance, in sample order.
    pub chamfer_distances: Vec<Vec<f64>>,
}

impl RunStats {
    /// From samples in pooled order.
    pub fn from_samples(samples: &[SampleResult]) -> Self {
        let steps = samples.first().map_or(0, |s| s.metrics.chamfer.len());
        let chamfer_distances: Vec<Vec<f64>> = (0..steps)
            .map(|k| samples.iter().map(|s| s.metrics.chamfer[k]).collect())
            .collect();
        let quantile = [0.25, 0.5, 0.75]
            .iter()
            .map(|&q| {
                chamfer_distances
                    .iter()
                    .map(|c| quantile_linear(c, q))
                    .collect()
            })
            .collect();
        Self {
            mean: chamfer_distances.iter().map(|c| mean(c)).collect(),
            std: chamfer_distances.iter().map(|c| std_sample(c)).collect(),
            quantile,
            chamfer_distances,
        }
    }

    fn entries(&self) -> Vec<(String, Yaml)> {
        let nested = |v: &[Vec<f64>]| Yaml::Seq(v.iter().map(|r| Yaml::floats(r)).collect());
        vec![
            ("mean".into(), Yaml::floats(&self.mean)),
            ("std".into(), Yaml::floats(&self.std)),
            ("quantile".into(), nested(&self.quantile)),
            ("chamfer_distances".into(), nested(&self.chamfer_distances)),
        ]
    }

    /// The file text, laid out as the reference's `yaml.dump` lays it out.
    pub fn to_yaml(&self) -> String {
        Yaml::Map(self.entries()).to_text()
    }
}

/// What a shard's file holds beyond the reference's keys.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShardResults {
    /// Which shard.
    pub shard: Shard,
    /// Samples of the whole (unsharded) run.
    pub total_samples: usize,
    /// Points per cloud of the sampled Chamfer variant (`None`: all points).
    pub cd_samples: Option<usize>,
    /// Seed of the sampled Chamfer variant (shards must share it).
    pub cd_seed: u64,
    /// This shard's samples, in pooled order.
    pub samples: Vec<SampleResult>,
}

impl ShardResults {
    fn to_yaml(&self) -> Yaml {
        let ints = |v: &[usize]| Yaml::Seq(v.iter().map(|&x| Yaml::Int(x as i64)).collect());
        let samples = self
            .samples
            .iter()
            .map(|r| {
                let s = &r.metrics;
                let mut m = vec![
                    ("index".into(), Yaml::Int(r.index as i64)),
                    ("sequence".into(), Yaml::Str(r.sequence.clone())),
                    ("frame".into(), Yaml::Int(r.frame as i64)),
                    ("chamfer".into(), Yaml::floats(&s.chamfer)),
                    ("range_l1".into(), Yaml::floats(&s.range_l1)),
                    ("mask_bce".into(), Yaml::floats(&s.mask_bce)),
                    ("predicted_points".into(), ints(&s.predicted_points)),
                    ("target_points".into(), ints(&s.target_points)),
                ];
                if let Some(p) = &r.pose {
                    m.push(("pose".into(), pose_yaml(p)));
                }
                Yaml::Map(m)
            })
            .collect();
        let shard = Yaml::Map(vec![
            ("index".into(), Yaml::Int(self.shard.index as i64)),
            ("count".into(), Yaml::Int(self.shard.count as i64)),
        ]);
        Yaml::Map(vec![
            ("shard".into(), shard),
            ("total_samples".into(), Yaml::Int(self.total_samples as i64)),
            (
                "cd_samples".into(),
                Yaml::Int(self.cd_samples.map_or(-1, |k| k as i64)),
            ),
            // A string: a u64 seed may not fit YAML readers' i64.
            ("cd_seed".into(), Yaml::Str(self.cd_seed.to_string())),
            ("samples".into(), Yaml::Seq(samples)),
        ])
    }
}

/// A window's pose errors in a shard file (read back by serde as [`WindowPoseErrors`]).
fn pose_yaml(p: &WindowPoseErrors) -> Yaml {
    let mut m = Vec::new();
    if let Some(v) = &p.model {
        m.push(("model".into(), Yaml::floats(v)));
    }
    m.push(("copy_last".into(), Yaml::floats(&p.copy_last)));
    if let Some(v) = &p.odometry_sq {
        m.push(("odometry_sq".into(), Yaml::floats(v)));
    }
    m.push(("coasted".into(), Yaml::Int(p.coasted as i64)));
    Yaml::Map(m)
}

/// The pose-error keys of a run (`eval --odometry`), after the reference's four.
fn pose_entries(samples: &[SampleResult]) -> Vec<(String, Yaml)> {
    let mut sorted: Vec<&SampleResult> = samples.iter().collect();
    sorted.sort_by_key(|r| r.index);
    let windows: Vec<&WindowPoseErrors> = sorted.iter().filter_map(|r| r.pose.as_ref()).collect();
    let Some(p) = summarize_pose(&windows) else {
        return Vec::new();
    };
    let mut e = vec![
        ("pose_error".into(), Yaml::floats(&p.pose_error)),
        ("pose_error_mean".into(), Yaml::Float(p.pose_error_mean)),
        (
            "pose_error_copy_last".into(),
            Yaml::floats(&p.pose_error_copy_last),
        ),
        (
            "pose_error_copy_last_mean".into(),
            Yaml::Float(p.pose_error_copy_last_mean),
        ),
    ];
    if let Some(a) = p.odometry_ape_m {
        e.push(("odometry_ape_m".into(), Yaml::Float(a)));
    }
    e
}

/// `stats_<YYYYmmdd_HHMMSS>.yml` (UTC), with `_shard<K>of<N>` for a shard so shards
/// that finish in the same second do not collide.
pub fn stats_file_name(unix_seconds: u64, shard: Option<Shard>) -> String {
    let t = utc_stamp(unix_seconds);
    match shard {
        None => format!("stats_{t}.yml"),
        Some(s) => format!("stats_{t}_shard{}of{}.yml", s.index, s.count),
    }
}

/// Writes the stats of `samples` (a whole run, or with `shard` one shard of it, then
/// with every sample's metrics) into `dir`, atomically; returns the path.
pub fn write_stats(
    dir: &Path,
    samples: &[SampleResult],
    shard: Option<&ShardResults>,
) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let path = dir.join(stats_file_name(now, shard.map(|s| s.shard)));
    let mut entries = RunStats::from_samples(samples).entries();
    entries.extend(pose_entries(samples));
    if let Some(s) = shard {
        entries.push(("atppnet".into(), s.to_yaml()));
    }
    atomic_write(&path, Yaml::Map(entries).to_text().as_bytes())?;
    Ok(path)
}

#[derive(serde::Deserialize)]
struct ShardFileDe {
    atppnet: Option<ShardDe>,
}

#[derive(serde::Deserialize)]
struct ShardDe {
    shard: Shard,
    total_samples: usize,
    cd_samples: i64,
    cd_seed: String,
    samples: Vec<SampleResult>,
}

/// Reads the per-sample results of a shard's stats file.
pub fn read_shard(path: &Path) -> Result<ShardResults> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let doc: ShardFileDe = serde_norway::from_str(&text)
        .map_err(|e| Error::format(path, format!("not a stats file: {e}")))?;
    let Some(s) = doc.atppnet else {
        return Err(Error::format(
            path,
            "has no per-sample results (`atppnet` key): write shards with eval --shard K/N",
        ));
    };
    if s.shard.count == 0 || s.shard.index >= s.shard.count {
        return Err(Error::format(path, format!("bad shard {:?}", s.shard)));
    }
    Ok(ShardResults {
        shard: s.shard,
        total_samples: s.total_samples,
        cd_samples: usize::try_from(s.cd_samples).ok(),
        cd_seed: s
            .cd_seed
            .parse()
            .map_err(|_| Error::format(path, format!("bad cd_seed `{}`", s.cd_seed)))?,
        samples: s.samples,
    })
}

/// Pools shards into the samples of one run, in pooled order: every shard of the same
/// `N` once, the same total and Chamfer variant, every sample index exactly once.
pub fn merge_shards(
    shards: &[(PathBuf, ShardResults)],
) -> Result<(Vec<SampleResult>, Option<usize>)> {
    let Some((p0, first)) = shards.first() else {
        return Err(Error::Config("no shard files given".into()));
    };
    let n = first.shard.count;
    let mut seen = vec![None::<&Path>; n];
    for (p, s) in shards {
        if s.shard.count != n || s.total_samples != first.total_samples {
            return Err(Error::format(
                p,
                format!(
                    "shard {}/{} of {} samples does not belong with {} (shard {}/{n} of {})",
                    s.shard.index,
                    s.shard.count,
                    s.total_samples,
                    p0.display(),
                    first.shard.index,
                    first.total_samples
                ),
            ));
        }
        let seed_matters = s.cd_samples.is_some();
        if s.cd_samples != first.cd_samples || (seed_matters && s.cd_seed != first.cd_seed) {
            return Err(Error::format(
                p,
                format!("Chamfer variant differs from {}", p0.display()),
            ));
        }
        if let Some(other) = seen[s.shard.index].replace(p) {
            return Err(Error::format(
                p,
                format!("shard {}/{n} is also in {}", s.shard.index, other.display()),
            ));
        }
    }
    if let Some(k) = seen.iter().position(|s| s.is_none()) {
        return Err(Error::Config(format!("shard {k}/{n} is missing")));
    }
    let mut all: Vec<SampleResult> = shards.iter().flat_map(|(_, s)| s.samples.clone()).collect();
    all.sort_by_key(|s| s.index);
    let complete =
        all.len() == first.total_samples && all.iter().enumerate().all(|(i, s)| s.index == i);
    if !complete {
        return Err(Error::Config(format!(
            "the shards hold {} samples, not each of the run's {} once",
            all.len(),
            first.total_samples
        )));
    }
    Ok((all, first.cd_samples))
}

/// `YYYYmmdd_HHMMSS` of a Unix time, UTC (civil-from-days, proleptic Gregorian).
fn utc_stamp(t: u64) -> String {
    let (days, secs) = ((t / 86_400) as i64, t % 86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}_{:02}{:02}{:02}",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_carry_utc_time_and_shard() {
        // date -u -d @1797338877 +%Y%m%d_%H%M%S == 20261215_124757
        assert_eq!(
            stats_file_name(1_797_338_877, None),
            "stats_20261215_124757.yml"
        );
        assert_eq!(utc_stamp(951_782_400), "20000229_000000");
        assert_eq!(
            stats_file_name(0, Some(Shard { index: 1, count: 3 })),
            "stats_19700101_000000_shard1of3.yml"
        );
    }
}
