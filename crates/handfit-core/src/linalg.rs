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

/// `P ← P − c · b bᵀ` on the lower triangle only (column by column, contiguous; columns
/// with `b_j = 0` are skipped). Call [`mirror_lower`] once the batch of updates is done.
#[inline]
pub(crate) fn rank_one_downdate_lower(p: &mut DMatrix<f64>, b: &[f64], c: f64) {
    let d = b.len();
    let data = p.as_mut_slice();
    for (j, &bj) in b.iter().enumerate() {
        let cj = c * bj;
        if cj == 0.0 {
            continue;
        }
        for (pij, &bi) in data[j * d + j..(j + 1) * d].iter_mut().zip(&b[j..]) {
            *pij -= bi * cj;
        }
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
        let d = 7;
        let a = DMatrix::from_fn(d, d, |i, j| ((i * 3 + j * 5) % 7) as f64 - 3.0);
        let p0 = &a * a.transpose() + DMatrix::identity(d, d);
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
        rank_one_downdate_lower(&mut p, &b, 0.25);
        mirror_lower(&mut p);
        assert!((&p - &expected).amax() < 1e-12);
        assert_eq!(p, p.transpose());
    }
}
