//! `atppnet merge-stats`: pools the stats files of `eval --shard K/N` runs into the
//! statistics of one run.

use std::path::PathBuf;

use crate::error::Result;
use crate::eval::{merge_shards, read_shard, summarize_results, write_stats};

/// Arguments of `atppnet merge-stats`.
#[derive(Debug, Clone, clap::Args)]
pub struct MergeStatsArgs {
    /// The shards' stats files (`stats_<time>_shard<K>of<N>.yml`), every K of one N.
    #[arg(required = true, num_args = 1..)]
    pub files: Vec<PathBuf>,
    /// Write the pooled run's `stats_<time>.yml` (the reference's keys) into this folder.
    #[arg(long)]
    pub stats_dir: Option<PathBuf>,
    /// Print one JSON object (as `eval --json` of one run) instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Runs `atppnet merge-stats`.
pub fn run(a: &MergeStatsArgs) -> Result<()> {
    let shards = a
        .files
        .iter()
        .map(|p| read_shard(p).map(|s| (p.clone(), s)))
        .collect::<Result<Vec<_>>>()?;
    let (samples, cd_samples) = merge_shards(&shards)?;
    if let Some(dir) = &a.stats_dir {
        let path = write_stats(dir, &samples, None)?;
        eprintln!("wrote {}", path.display());
    }
    super::eval::print_summary(&summarize_results(&samples, cd_samples)?, a.json)
}
