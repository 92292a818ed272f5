//! Robust summaries of samples: the median and the median absolute deviation.

/// The factor that turns a median absolute deviation into a standard deviation for
/// normally distributed samples (1 / Φ⁻¹(3/4)).
pub const MAD_TO_STD: f64 = 1.4826;

/// The median of `values`: the middle value of the sorted samples, the mean of the middle
/// two for an even count; `None` when `values` is empty. NaNs sort by [`f64::total_cmp`].
pub fn median(values: &[f64]) -> Option<f64> {
    median_in_place(&mut values.to_vec())
}

/// [`median`] without the copy: `values` is reordered (partly sorted) instead. The same
/// value to the bit: the middle sample is the one a sort puts there (samples equal under
/// [`f64::total_cmp`] are equal bits), found by `select_nth_unstable_by` in O(n), and for
/// an even count its lower neighbour is the largest of the samples below it.
pub fn median_in_place(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let n = values.len();
    let (below, &mut middle, _) = values.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        return Some(middle);
    }
    let lower = below.iter().copied().max_by(f64::total_cmp)?;
    Some(0.5 * (lower + middle))
}

/// The median absolute deviation from the median of `values` (unscaled: times
/// [`MAD_TO_STD`] it estimates a normal standard deviation); `None` when `values` is empty.
pub fn mad(values: &[f64]) -> Option<f64> {
    let m = median(values)?;
    let mut deviations: Vec<f64> = values.iter().map(|x| (x - m).abs()).collect();
    median_in_place(&mut deviations)
}

/// The finite-sample correction `b_n` of [`MAD_TO_STD`] for `n` samples (Croux & Rousseeuw
/// 1992, as in LIBRA's `madc`): `b_n · MAD_TO_STD · mad` is unbiased for a normal standard
/// deviation, where the asymptotic factor alone underestimates it by up to a third for a
/// handful of samples. Tabulated for n = 2…9, `n / (n − 0.8)` beyond; 1 for fewer than two
/// samples (no spread is measured).
pub fn mad_small_sample_factor(n: usize) -> f64 {
    const TABLE: [f64; 8] = [1.196, 1.495, 1.363, 1.206, 1.200, 1.140, 1.129, 1.107];
    match n {
        0 | 1 => 1.0,
        2..=9 => TABLE[n - 2],
        _ => n as f64 / (n as f64 - 0.8),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians_of_odd_even_and_empty_samples() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&[]), None);
        assert_eq!(mad(&[1.0, 2.0, 3.0, 4.0, 100.0]), Some(1.0));
        assert_eq!(mad(&[]), None);
    }

    /// The sorted definition of the median, as `median` computed it before it selected.
    fn sorted_median(values: &[f64]) -> Option<f64> {
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let m = v.len() / 2;
        (!v.is_empty()).then(|| if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) })
    }

    #[test]
    fn selected_medians_are_the_sorted_ones_to_the_bit() {
        let mut state = 11u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            state >> 11
        };
        for trial in 0..5000 {
            let n = (next() % 40) as usize;
            // Few distinct values (ties), signed zeros, infinities and NaNs among them.
            let values: Vec<f64> = (0..n)
                .map(|_| match next() % 12 {
                    0 => 0.0,
                    1 => -0.0,
                    2 => f64::INFINITY,
                    3 if trial % 5 == 0 => f64::NAN,
                    4 => (next() % 4) as f64,
                    _ => (next() as f64 / (1u64 << 53) as f64 - 0.5) * 1e3,
                })
                .collect();
            let want = sorted_median(&values);
            let got = median_in_place(&mut values.clone());
            assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "{values:?}");
            assert_eq!(median(&values).map(f64::to_bits), want.map(f64::to_bits));
        }
    }

    #[test]
    fn the_small_sample_factor_makes_the_mad_unbiased_for_a_normal_std() {
        // Normal draws by Box–Muller from a seeded LCG; the mean of b_n · 1.4826 · MAD over
        // many samples of n is σ = 1 within the Monte-Carlo error, where the asymptotic
        // factor alone falls short for small n.
        let mut state = 7u64;
        let mut uniform = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let mut normal = move || (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos();
        for n in [2usize, 3, 5, 9, 15] {
            let trials = 40_000;
            let (mut plain, mut corrected) = (0.0, 0.0);
            for _ in 0..trials {
                let x: Vec<f64> = (0..n).map(|_| normal()).collect();
                let m = MAD_TO_STD * mad(&x).unwrap_or(f64::NAN);
                plain += m / trials as f64;
                corrected += mad_small_sample_factor(n) * m / trials as f64;
            }
            assert!((corrected - 1.0).abs() < 0.02, "n = {n}: corrected mean {corrected}");
            assert!(plain < 0.97 * corrected, "n = {n}: the asymptotic factor alone gives {plain}");
        }
        assert_eq!(mad_small_sample_factor(1), 1.0);
        assert!((mad_small_sample_factor(20) - 20.0 / 19.2).abs() < 1e-15);
    }
}
