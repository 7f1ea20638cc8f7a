//! Seeded, reproducible sampling without replacement for the sampled Chamfer variant.
//!
//! A tiny self-contained generator (SplitMix64) instead of a `rand` dependency: the
//! stream for a given seed must never change across releases, or reported sampled
//! Chamfer numbers would stop being reproducible.

use crate::rng::SplitMix64;

/// `k` distinct indices drawn uniformly from `0..n` (partial Fisher-Yates), in draw
/// order. `k` is capped at `n`.
pub fn sample_indices(rng: &mut SplitMix64, n: usize, k: usize) -> Vec<usize> {
    let k = k.min(n);
    let mut idx: Vec<usize> = (0..n).collect();
    for i in 0..k {
        let j = i + rng.below((n - i) as u64) as usize;
        idx.swap(i, j);
    }
    idx.truncate(k);
    idx
}

/// Mixes a base seed with a sample and step number into an independent stream seed, so
/// each (sample, step) pair of an evaluation draws its own reproducible subset.
pub fn derive_seed(seed: u64, sample: u64, step: u64) -> u64 {
    let mut r = SplitMix64::new(seed ^ sample.wrapping_mul(0xd1b5_4a32_d192_ed03));
    let a = r.next_u64();
    SplitMix64::new(a ^ step.wrapping_mul(0x8cb9_2ba7_2f3d_8dd7)).next_u64()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_are_distinct_reproducible_and_uniform() {
        let mut r = SplitMix64::new(7);
        let s = sample_indices(&mut r, 1000, 300);
        let mut u = s.clone();
        u.sort_unstable();
        u.dedup();
        assert_eq!(u.len(), 300);
        assert!(s.iter().all(|&i| i < 1000));
        assert_eq!(s, sample_indices(&mut SplitMix64::new(7), 1000, 300));
        assert_ne!(s, sample_indices(&mut SplitMix64::new(8), 1000, 300));
        assert_eq!(sample_indices(&mut r, 5, 10).len(), 5);
        // Each index of 0..10 drawn ~k/n of the time: 20000 draws of 3 -> 6000 each.
        let mut counts = [0usize; 10];
        for _ in 0..20000 {
            for i in sample_indices(&mut r, 10, 3) {
                counts[i] += 1;
            }
        }
        // 6000 +- 5 sigma (sigma ~ 65).
        assert!(
            counts.iter().all(|&c| (5675..6325).contains(&c)),
            "{counts:?}"
        );
    }
}
