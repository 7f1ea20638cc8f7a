//! Statistics over samples as the reference's `on_test_epoch_end` computes them:
//! `torch.mean`, `torch.std` (Bessel's correction, `n - 1`) and `torch.quantile` with its
//! default linear interpolation (the same rule as numpy's `np.percentile`). The
//! population std (numpy's default) is kept for callers who want it.

/// Arithmetic mean (`NaN` for no values, like numpy).
pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.iter().sum::<f64>() / v.len() as f64
}

/// Population standard deviation (numpy's default `ddof = 0`): over the samples of a
/// sequence, which are the whole population being reported.
pub fn std_population(v: &[f64]) -> f64 {
    let m = mean(v);
    if v.is_empty() {
        return f64::NAN;
    }
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt()
}

/// Sample standard deviation with Bessel's correction (`torch.std`'s default,
/// `unbiased=True`): what the reference's stats file reports. `NaN` for fewer than two
/// values, as torch gives.
pub fn std_sample(v: &[f64]) -> f64 {
    if v.len() < 2 {
        return f64::NAN;
    }
    let m = mean(v);
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// The `q`-quantile (`0 <= q <= 1`) with numpy's default "linear" method: sorted values
/// `x`, position `q (n - 1)`, linear interpolation between its neighbours. `NaN` for no
/// values; NaNs sort last (as numpy's sort does, which then returns NaN for the upper
/// quantiles). `torch.quantile`'s default "linear" uses the same position and lerp.
pub fn quantile_linear(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(s.len() - 1);
    let t = pos - lo as f64;
    let (a, b) = (s[lo], s[hi]);
    // numpy's _lerp: a + (b - a) t, evaluated from the nearer end for t >= 0.5.
    if t >= 0.5 {
        b - (b - a) * (1.0 - t)
    } else {
        a + (b - a) * t
    }
}

/// `[q25, q50, q75]` (`torch.quantile(v, [0.25, 0.5, 0.75])`, numpy
/// `np.percentile(v, [25, 50, 75])`).
pub fn quartiles(v: &[f64]) -> [f64; 3] {
    [
        quantile_linear(v, 0.25),
        quantile_linear(v, 0.5),
        quantile_linear(v, 0.75),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_numpy_on_small_cases() {
        // np.percentile([3, 1, 4, 1, 5], [25, 50, 75]) == [1., 3., 4.]
        assert_eq!(quartiles(&[3.0, 1.0, 4.0, 1.0, 5.0]), [1.0, 3.0, 4.0]);
        // np.percentile([1, 2, 3, 4], [25, 50, 75]) == [1.75, 2.5, 3.25]
        assert_eq!(quartiles(&[1.0, 2.0, 3.0, 4.0]), [1.75, 2.5, 3.25]);
        // np.std([1, 2, 3, 4]) == 1.118033988749895
        assert!((std_population(&[1.0, 2.0, 3.0, 4.0]) - 1.118033988749895).abs() < 1e-15);
        assert_eq!(quartiles(&[7.0]), [7.0; 3]);
        // torch.std(torch.tensor([1., 2., 3., 4.], dtype=torch.float64)) == 1.2909944487358056
        assert!((std_sample(&[1.0, 2.0, 3.0, 4.0]) - 1.2909944487358056).abs() < 1e-15);
        assert!(std_sample(&[7.0]).is_nan());
        assert!(mean(&[]).is_nan());
    }
}
