//! Small dense kernels of the per-frame loop on a symmetric matrix held in its lower
//! triangle during a batch of updates (contiguous column access), then mirrored once.

use nalgebra::DMatrix;

/// `out += v · P[:, k]` for the symmetric `P` whose lower triangle is current: rows
/// `i ≥ k` come from column k (contiguous), rows `i < k` from row k.
#[inline]
pub(crate) fn sym_column_axpy(p: &DMatrix<f64>, k: usize, v: f64, out: &mut [f64]) {
    let d = out.len();
    let data = p.as_slice();
    for (i, o) in out[..k].iter_mut().enumerate() {
        *o += v * data[i * d + k];
    }
    for (o, &pik) in out[k..].iter_mut().zip(&data[k * d + k..(k + 1) * d]) {
        *o += v * pik;
    }
}

/// `P ← P − Σₙ wₙ · bₙ bₙᵀ` on the lower triangle only, for `N` vectors at once: one pass
/// over the triangle instead of `N` (each element is loaded and stored once), which is
/// what makes blocks of sequential scalar updates cheaper than one update at a time.
/// Columns where every `wₙ bₙ[j]` is zero are skipped.
#[inline]
pub(crate) fn rank_n_downdate_lower<const N: usize>(p: &mut DMatrix<f64>, b: [&[f64]; N], w: [f64; N]) {
    let d = p.nrows();
    let data = p.as_mut_slice();
    for j in 0..d {
        let c: [f64; N] = std::array::from_fn(|n| w[n] * b[n][j]);
        if c.iter().all(|&v| v == 0.0) {
            continue;
        }
        let col = &mut data[j * d + j..(j + 1) * d];
        // Slices of the column's exact length, so the loop below has no bounds checks and
        // vectorises.
        let bj: [&[f64]; N] = std::array::from_fn(|n| &b[n][j..j + col.len()]);
        for (r, pij) in col.iter_mut().enumerate() {
            let mut acc = 0.0;
            for n in 0..N {
                acc += bj[n][r] * c[n];
            }
            *pij -= acc;
        }
    }
}

/// One entry of `A − (r gᵀ + g rᵀ)/σ + coef · g gᵀ` (see [`project_lower`]).
#[inline]
pub(crate) fn projected_entry(a: f64, gi: f64, gj: f64, ri: f64, rj: f64, sigma: f64, coef: f64) -> f64 {
    a - (ri * gj + gi * rj) / sigma + coef * gi * gj
}

/// `P ← P − (r gᵀ + g rᵀ)/σ + coef · g gᵀ` on the lower triangle only (with `r = Pφ`,
/// `σ = φᵀg` and `coef = φᵀr/σ²` this is `(I − gφᵀ/σ) P (I − φgᵀ/σ)`). Columns where both
/// `g[j]` and `r[j]` are zero are skipped.
pub(crate) fn project_lower(p: &mut DMatrix<f64>, g: &[f64], r: &[f64], sigma: f64, coef: f64) {
    let d = p.nrows();
    let data = p.as_mut_slice();
    for j in 0..d {
        if g[j] == 0.0 && r[j] == 0.0 {
            continue;
        }
        for (i, pij) in data[j * d + j..(j + 1) * d].iter_mut().enumerate() {
            let i = i + j;
            *pij = projected_entry(*pij, g[i], g[j], r[i], r[j], sigma, coef);
        }
    }
}

/// Sets row and column `k` of `P`'s lower triangle to `factor · g`.
pub(crate) fn pin_lower(p: &mut DMatrix<f64>, k: usize, factor: f64, g: &[f64]) {
    let d = p.nrows();
    for j in 0..k {
        p[(k, j)] = factor * g[j];
    }
    for i in k..d {
        p[(i, k)] = factor * g[i];
    }
}

/// Copies the lower triangle onto the upper one, making `P` exactly symmetric.
#[inline]
pub(crate) fn mirror_lower(p: &mut DMatrix<f64>) {
    let d = p.nrows();
    for j in 0..d {
        for i in j + 1..d {
            p[(j, i)] = p[(i, j)];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lower_triangle_kernels_equal_dense_formulas() {
        use rand::SeedableRng;
        let d = 7;
        let p0 = crate::testing::random_spd(d, &mut rand::rngs::StdRng::seed_from_u64(7));
        let b: Vec<f64> = (0..d).map(|i| if i == 2 { 0.0 } else { 0.3 * i as f64 - 1.0 }).collect();
        let bv = nalgebra::DVector::from_column_slice(&b);
        let expected = &p0 - &bv * bv.transpose() * 0.25;
        let mut p = p0.clone();
        // Poison the upper triangle: the kernels must not read it.
        for j in 0..d {
            for i in 0..j {
                p[(i, j)] = f64::NAN;
            }
        }
        let mut col = vec![0.0; d];
        sym_column_axpy(&p, 4, 2.0, &mut col);
        for i in 0..d {
            assert!((col[i] - 2.0 * p0[(i, 4)]).abs() < 1e-12);
        }
        rank_n_downdate_lower(&mut p, [&b], [0.25]);
        mirror_lower(&mut p);
        assert!((&p - &expected).amax() < 1e-12);
        assert_eq!(p, p.transpose());
    }

    #[test]
    fn rank_n_downdate_equals_the_dense_sum() {
        use rand::SeedableRng;
        let d = 9;
        let p0 = crate::testing::random_spd(d, &mut rand::rngs::StdRng::seed_from_u64(9));
        let vecs: Vec<Vec<f64>> =
            (0..4).map(|n| (0..d).map(|i| if i == n { 0.0 } else { (i as f64 - n as f64) * 0.37 }).collect()).collect();
        let w = [0.5, 0.0, 1.25, 0.1];
        let mut expected = p0.clone();
        for (v, &wn) in vecs.iter().zip(&w) {
            let bv = nalgebra::DVector::from_column_slice(v);
            expected -= &bv * bv.transpose() * wn;
        }
        let mut p = p0.clone();
        for j in 0..d {
            for i in 0..j {
                p[(i, j)] = f64::NAN;
            }
        }
        rank_n_downdate_lower(&mut p, [&vecs[0], &vecs[1], &vecs[2], &vecs[3]], w);
        mirror_lower(&mut p);
        assert!((&p - &expected).amax() < 1e-12, "{}", (&p - &expected).amax());
    }
}
