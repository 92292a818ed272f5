//! Small dense kernels of the per-frame loop on a symmetric matrix held in its lower
//! triangle during a batch of updates (contiguous column access), then mirrored once.

use nalgebra::DMatrix;

/// `out += v · P[:, k]` for the symmetric `P` whose lower triangle is current: rows
/// `i ≥ k` come from column k (contiguous), rows `i < k` from row k.
#[inline]
pub(crate) fn sym_column_axpy(p: &DMatrix<f64>, k: usize, v: f64, out: &mut [f64]) {
    let d = out.len();
    let data = p.as_slice();
    for (o, &pki) in out[..k].iter_mut().zip(data[k..].iter().step_by(d)) {
        *o += v * pki;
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

/// `out ← a · b` for small column-major matrices, column by column as axpys of `a`'s
/// columns (contiguous, vectorised, and allocation free: nalgebra's `gemm` goes through
/// `matrixmultiply`, which allocates packing buffers on every call).
pub(crate) fn matmul_into(out: &mut DMatrix<f64>, a: &DMatrix<f64>, b: &DMatrix<f64>) {
    let (n, k) = a.shape();
    debug_assert_eq!(b.nrows(), k);
    debug_assert_eq!(out.shape(), (n, b.ncols()));
    out.fill(0.0);
    let ad = a.as_slice();
    for c in 0..b.ncols() {
        let oc = &mut out.as_mut_slice()[c * n..(c + 1) * n];
        for j in 0..k {
            let bjc = b[(j, c)];
            if bjc != 0.0 {
                for (o, &aij) in oc.iter_mut().zip(&ad[j * n..(j + 1) * n]) {
                    *o += aij * bjc;
                }
            }
        }
    }
}

/// `X ← X A⁻¹` for `A = L Lᵀ`, with `L` in the lower triangle of `l` (its strict upper
/// triangle is not read). `X` is r × n column-major, so each step is an axpy along a
/// contiguous column of `X` scaled by an entry of a column of `L`.
pub(crate) fn right_solve_cholesky_in_place(l: &DMatrix<f64>, x: &mut DMatrix<f64>) {
    let n = l.nrows();
    let r = x.nrows();
    let ld = l.as_slice();
    let xd = x.as_mut_slice();
    // Z Lᵀ = X: column i of Z is final once the earlier ones are eliminated.
    for i in 0..n {
        let (head, tail) = xd.split_at_mut((i + 1) * r);
        let zi = &mut head[i * r..];
        let lii = ld[i * n + i];
        zi.iter_mut().for_each(|z| *z /= lii);
        for (jj, col) in tail.chunks_exact_mut(r).enumerate() {
            let lji = ld[i * n + i + 1 + jj];
            for (c, &z) in col.iter_mut().zip(zi.iter()) {
                *c -= lji * z;
            }
        }
    }
    // K L = Z, from the last column back.
    for j in (0..n).rev() {
        let (head, tail) = xd.split_at_mut((j + 1) * r);
        let kj = &mut head[j * r..];
        for (ii, col) in tail.chunks_exact(r).enumerate() {
            let lij = ld[j * n + j + 1 + ii];
            for (k, &c) in kj.iter_mut().zip(col) {
                *k -= lij * c;
            }
        }
        let ljj = ld[j * n + j];
        kj.iter_mut().for_each(|k| *k /= ljj);
    }
}

/// `out ← out − a bᵀ` for column-major `a` (r × k) and `b` (c × k), as axpys along the
/// columns of `a`.
pub(crate) fn sub_abt_in_place(out: &mut DMatrix<f64>, a: &DMatrix<f64>, b: &DMatrix<f64>) {
    let (r, k) = a.shape();
    debug_assert_eq!(b.ncols(), k);
    debug_assert_eq!(out.shape(), (r, b.nrows()));
    let c = b.nrows();
    let (ad, bd) = (a.as_slice(), b.as_slice());
    let od = out.as_mut_slice();
    for col in 0..c {
        let oc = &mut od[col * r..(col + 1) * r];
        for j in 0..k {
            let bcj = bd[j * c + col];
            for (o, &aij) in oc.iter_mut().zip(&ad[j * r..(j + 1) * r]) {
                *o -= aij * bcj;
            }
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
        rank_n_downdate_lower(&mut p, [&b], [0.25]);
        mirror_lower(&mut p);
        assert!((&p - &expected).amax() < 1e-12);
        assert_eq!(p, p.transpose());
    }

    #[test]
    fn matmul_into_equals_the_product() {
        let a = DMatrix::from_fn(5, 3, |i, j| (i as f64 - 2.0) * 0.7 + j as f64);
        let b = DMatrix::from_fn(3, 4, |i, j| if i == 1 && j == 2 { 0.0 } else { (i * 4 + j) as f64 * 0.3 - 1.0 });
        let mut out = DMatrix::from_element(5, 4, f64::NAN);
        matmul_into(&mut out, &a, &b);
        assert!((&out - &a * &b).amax() < 1e-12);
    }

    #[test]
    fn right_cholesky_solve_and_abt_equal_the_dense_forms() {
        let n = 6;
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 5 + j * 3) % 7) as f64 - 3.0);
        let spd = &a * a.transpose() + DMatrix::identity(n, n);
        let mut l = spd.clone().cholesky().unwrap().unpack();
        for j in 0..n {
            for i in 0..j {
                l[(i, j)] = f64::NAN; // the strict upper triangle must not be read
            }
        }
        let x0 = DMatrix::from_fn(3, n, |i, j| (i as f64 - j as f64) * 0.4 + 1.0);
        let mut x = x0.clone();
        right_solve_cholesky_in_place(&l, &mut x);
        assert!((&x * &spd - &x0).amax() < 1e-10, "{}", (&x * &spd - &x0).amax());
        let b = DMatrix::from_fn(4, n, |i, j| (i * j) as f64 * 0.1 - 0.5);
        let mut out = DMatrix::from_element(3, 4, 1.0);
        sub_abt_in_place(&mut out, &x0, &b);
        let want = DMatrix::from_element(3, 4, 1.0) - &x0 * b.transpose();
        assert!((&out - &want).amax() < 1e-12);
    }

    #[test]
    fn rank_n_downdate_equals_the_dense_sum() {
        let d = 9;
        let a = DMatrix::from_fn(d, d, |i, j| ((i * 7 + j * 3) % 11) as f64 - 5.0);
        let p0 = &a * a.transpose() + DMatrix::identity(d, d);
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
