//! Robust summaries of samples: the median and the median absolute deviation.

/// The factor that turns a median absolute deviation into a standard deviation for
/// normally distributed samples (1 / Φ⁻¹(3/4)).
pub const MAD_TO_STD: f64 = 1.4826;

/// The median of `values`: the middle value of the sorted samples, the mean of the middle
/// two for an even count; `None` when `values` is empty. NaNs sort by [`f64::total_cmp`].
pub fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) })
}

/// The median absolute deviation from the median of `values` (unscaled: times
/// [`MAD_TO_STD`] it estimates a normal standard deviation); `None` when `values` is empty.
pub fn mad(values: &[f64]) -> Option<f64> {
    let m = median(values)?;
    let deviations: Vec<f64> = values.iter().map(|x| (x - m).abs()).collect();
    median(&deviations)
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
}
