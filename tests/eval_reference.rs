//! The stats file against goldens made by the reference's own computation and dump
//! (`tools/reference/make_stats_golden.py`: `torch.mean`, `torch.std`, `torch.quantile`
//! over a [steps, samples] tensor, `yaml.dump(..., default_flow_style=False)`): the same
//! lines, numbers within 1e-12 relative (float64 sums in another order).

use std::path::PathBuf;

use atppnet::eval::{RunStats, SampleResult};
use atppnet::metrics::SampleMetrics;

fn golden(name: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden/stats")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Samples whose per-step Chamfer distances are the golden's `chamfer_distances` columns.
fn samples_of(text: &str) -> Vec<SampleResult> {
    let doc: serde_norway::Value = serde_norway::from_str(text).unwrap();
    let cd: Vec<Vec<f64>> = serde_norway::from_value(doc["chamfer_distances"].clone()).unwrap();
    (0..cd[0].len())
        .map(|i| SampleResult {
            index: i,
            sequence: "08".into(),
            frame: i + 4,
            metrics: SampleMetrics {
                chamfer: cd.iter().map(|row| row[i]).collect(),
                range_l1: vec![0.0; cd.len()],
                mask_bce: vec![0.0; cd.len()],
                predicted_points: vec![0; cd.len()],
                target_points: vec![0; cd.len()],
            },
            pose: None,
        })
        .collect()
}

fn number(line: &str) -> Option<f64> {
    let v = line.trim_start_matches([' ', '-']);
    match v {
        ".nan" => Some(f64::NAN),
        _ => v.parse().ok(),
    }
}

fn assert_same_file(got: &str, want: &str) {
    let (g, w): (Vec<&str>, Vec<&str>) = (got.lines().collect(), want.lines().collect());
    assert_eq!(g.len(), w.len(), "line count\n{got}\n---\n{want}");
    for (i, (a, b)) in g.iter().zip(&w).enumerate() {
        match (number(a), number(b)) {
            (Some(x), Some(y)) => {
                let prefix = |l: &str| l.len() - l.trim_start_matches([' ', '-']).len();
                assert_eq!(prefix(a), prefix(b), "line {}: `{a}` vs `{b}`", i + 1);
                let same = (x.is_nan() && y.is_nan()) || (x - y).abs() <= 1e-12 * y.abs();
                assert!(same, "line {}: {x} vs {y}", i + 1);
            }
            _ => assert_eq!(a, b, "line {}", i + 1),
        }
    }
}

#[test]
fn stats_file_matches_the_references_computation_and_layout() {
    let want = golden("many.yml");
    let stats = RunStats::from_samples(&samples_of(&want));
    assert_same_file(&stats.to_yaml(), &want);
    // The distances themselves round-trip exactly (shortest digits, as Python's repr).
    let cd_lines = |t: &str| -> Vec<String> {
        t.lines()
            .skip(1)
            .take_while(|l| l.starts_with("- ") || l.starts_with("  - "))
            .map(String::from)
            .collect()
    };
    assert_eq!(cd_lines(&stats.to_yaml()), cd_lines(&want));
}

#[test]
fn one_sample_has_nan_std_as_torch() {
    let want = golden("one.yml");
    let stats = RunStats::from_samples(&samples_of(&want));
    assert!(stats.std.iter().all(|s| s.is_nan()));
    assert_same_file(&stats.to_yaml(), &want);
}
