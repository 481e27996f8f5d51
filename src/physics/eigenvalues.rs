//! The eigenvalues of a real square matrix, and nothing else: what the
//! stability of a periodic orbit needs of its monodromy (its spectral
//! radius).
//!
//! The matrix is balanced (rows and columns scaled by powers of 2 to like
//! norms, which changes no eigenvalue and no bit of one's accuracy),
//! reduced to upper Hessenberg form by elimination with partial pivoting,
//! and the Hessenberg matrix is brought to quasi-triangular form by
//! Francis's implicit double-shift QR iteration. Only the part of the
//! matrix that still holds undetermined eigenvalues (the active window)
//! is updated: no Schur vectors, no full triangular factor. nalgebra's
//! `complex_eigenvalues` updates the whole quasi-triangular factor and
//! does not balance: on matrices like the `-steady` presets' monodromies
//! (112 x 112) it takes 1.4 times as long (median of 40 pairs, 5.4 ms
//! against 3.9; 1.5 times on monodromies of the presets themselves), 1.7
//! times at 448 x 448, and its radius is off by up to 6e-14 where this
//! one's is off by 8e-15 (`grainlogic bench eigenvalues`). Built for
//! AVX-512 or AVX2 where the CPU has them, it takes 0.82 times the
//! portable build's time at 112 x 112 (1.35 against 1.64 ms on an AMD
//! Zen 5, 1.8 times as fast as nalgebra's there).
//!
//! Every operation is a plain IEEE multiply, add, divide or square root
//! in a fixed order, without fused multiply-adds in any build, so the
//! eigenvalues are the same bit for bit on every machine.

/// Sweeps of the QR iteration allowed per eigenvalue before giving up.
const MAX_SWEEPS: usize = 60;

/// The eigenvalues (real, imaginary parts) of the `n x n` matrix `a`,
/// row-major, which is overwritten; `None` if the iteration does not
/// converge (it does for any matrix in practice) or `a` holds a value that
/// is not finite.
pub fn eigenvalues(a: &mut [f64], n: usize) -> Option<Vec<(f64, f64)>> {
    assert_eq!(a.len(), n * n, "an n x n matrix");
    if a.iter().any(|v| !v.is_finite()) {
        return None;
    }
    // The row updates run eight or four entries at a time where the CPU
    // can (the same operations on each entry, so the same bits).
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU supports AVX-512F, checked just above.
        return unsafe { eigenvalues_avx512(a, n) };
    }
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { eigenvalues_avx2(a, n) };
    }
    eigenvalues_impl(a, n)
}

/// [`eigenvalues_impl`] compiled with AVX-512F (without FMA).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn eigenvalues_avx512(a: &mut [f64], n: usize) -> Option<Vec<(f64, f64)>> {
    eigenvalues_impl(a, n)
}

/// [`eigenvalues_impl`] compiled with AVX2 (without FMA).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn eigenvalues_avx2(a: &mut [f64], n: usize) -> Option<Vec<(f64, f64)>> {
    eigenvalues_impl(a, n)
}

/// [`eigenvalues`] of a finite matrix.
#[inline(always)]
fn eigenvalues_impl(a: &mut [f64], n: usize) -> Option<Vec<(f64, f64)>> {
    balance(a, n);
    hessenberg(a, n);
    quasi_triangular(a, n)
}

/// The largest modulus of the eigenvalues of a matrix given column by
/// column (as nalgebra stores it: read row by row, that is its transpose,
/// which has the same eigenvalues); `None` as [`eigenvalues`].
pub fn spectral_radius(columns: &[f64], n: usize) -> Option<f64> {
    Some(largest_modulus(&eigenvalues(&mut columns.to_vec(), n)?))
}

/// The largest modulus of eigenvalues `(re, im)`, each by a square root,
/// not `hypot` (a library function whose last bit may differ between
/// platforms); the moduli here are O(1).
pub fn largest_modulus(eigenvalues: &[(f64, f64)]) -> f64 {
    eigenvalues.iter().map(|&(re, im)| (re * re + im * im).sqrt()).fold(0.0, f64::max)
}

/// nalgebra's spectral radius of `m` (its real Schur form): the
/// fallback, and what `bench eigenvalues` compares with.
pub fn nalgebra_spectral_radius(m: &nalgebra::DMatrix<f64>) -> f64 {
    let ev: Vec<(f64, f64)> = m.clone().complex_eigenvalues().iter().map(|z| (z.re, z.im)).collect();
    largest_modulus(&ev)
}

/// A random matrix of order `n` with known eigenvalues, like a damped
/// orbit's monodromy: `S D S^-1` with `D` block diagonal, each 2 x 2 block
/// a rotation by an angle in (0.05, 3.1) scaled by a modulus from
/// `moduli` (a complex pair; for odd `n` a last 1 x 1 block holds a real
/// eigenvalue within the largest modulus), and `S = I + R / sqrt(n)` with
/// `R` uniform in [-1, 1]. The matrix (nalgebra's, column by column) and
/// its eigenvalues.
pub fn with_known_eigenvalues(
    n: usize,
    moduli: std::ops::Range<f64>,
    rng: &mut impl rand::Rng,
) -> (nalgebra::DMatrix<f64>, Vec<(f64, f64)>) {
    let top = moduli.end;
    let mut d = nalgebra::DMatrix::<f64>::zeros(n, n);
    let mut eigenvalues = Vec::with_capacity(n);
    for b in 0..n / 2 {
        let (r, t): (f64, f64) = (rng.random_range(moduli.clone()), rng.random_range(0.05..3.1));
        let (i, j) = (2 * b, 2 * b + 1);
        let (c, s) = (r * t.cos(), r * t.sin());
        (d[(i, i)], d[(i, j)], d[(j, i)], d[(j, j)]) = (c, -s, s, c);
        eigenvalues.extend([(c, s), (c, -s)]);
    }
    if n % 2 == 1 {
        let v: f64 = rng.random_range(-top..top);
        d[(n - 1, n - 1)] = v;
        eigenvalues.push((v, 0.0));
    }
    let scale = 1.0 / (n as f64).sqrt();
    let s = nalgebra::DMatrix::<f64>::from_fn(n, n, |i, j| {
        rng.random_range(-1.0..1.0) * scale + if i == j { 1.0 } else { 0.0 }
    });
    let inv = s.clone().try_inverse().unwrap_or_else(|| nalgebra::DMatrix::identity(n, n));
    (&s * d * inv, eigenvalues)
}

/// Scale row i by 1/f and column i by f (f a power of 2) until every
/// row's and column's off-diagonal norms are within a factor 2 of each
/// other: a similarity, exact in binary.
#[inline(always)]
fn balance(a: &mut [f64], n: usize) {
    loop {
        let mut changed = false;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in (0..n).filter(|&j| j != i) {
                c += a[j * n + i].abs();
                r += a[i * n + j].abs();
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let total = c + r;
            let mut f = 1.0;
            while c < r / 2.0 {
                f *= 2.0;
                c *= 4.0;
            }
            while c > r * 2.0 {
                f /= 2.0;
                c /= 4.0;
            }
            if (c + r) / f < 0.95 * total {
                changed = true;
                for v in &mut a[i * n..(i + 1) * n] {
                    *v /= f;
                }
                for row in a.chunks_mut(n) {
                    row[i] *= f;
                }
            }
        }
        if !changed {
            return;
        }
    }
}

/// Reduce to upper Hessenberg form by Gaussian elimination with partial
/// pivoting, a similarity `L^-1 A L`: for each column, the rows below the
/// subdiagonal lose their multiple of the pivot row, then the pivot column
/// gains the same multiples of those rows' columns (the eliminations of
/// one column commute, so they are applied together, each row's sum a
/// contiguous dot product). Below the subdiagonal is cleared.
#[inline(always)]
fn hessenberg(a: &mut [f64], n: usize) {
    let mut y = vec![0.0; n];
    for m in 1..n.saturating_sub(1) {
        // The pivot: the largest entry of column m - 1 below the diagonal.
        let (mut p, mut x) = (m, 0.0f64);
        for j in m..n {
            if a[j * n + m - 1].abs() > x.abs() {
                (p, x) = (j, a[j * n + m - 1]);
            }
        }
        if p != m {
            for j in m - 1..n {
                a.swap(p * n + j, m * n + j);
            }
            for row in a.chunks_mut(n) {
                row.swap(p, m);
            }
        }
        if x == 0.0 {
            continue;
        }
        let (top, rest) = a.split_at_mut((m + 1) * n);
        let pivot_row = &top[m * n + m..(m + 1) * n];
        for (row, yi) in rest.chunks_mut(n).zip(&mut y[m + 1..]) {
            *yi = row[m - 1] / x;
            row[m - 1] = 0.0;
            if *yi != 0.0 {
                for (v, w) in row[m..].iter_mut().zip(pivot_row) {
                    *v -= *yi * w;
                }
            }
        }
        let ys = &y[m + 1..];
        for row in a.chunks_mut(n) {
            let (head, tail) = row.split_at_mut(m + 1);
            head[m] += dot(tail, ys);
        }
    }
    for i in 2..n {
        a[i * n..i * n + i - 1].fill(0.0);
    }
}

/// The dot product of `a` and `b`, summed in four interleaved partial
/// sums (a fixed order, so the same bits everywhere; one running sum
/// would wait on each add).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut s = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            s[k] += x[k] * y[k];
        }
    }
    (s[0] + s[1]) + (s[2] + s[3]) + tail
}

/// `|a|` with the sign of `b`.
#[inline(always)]
fn with_sign(a: f64, b: f64) -> f64 {
    if b >= 0.0 {
        a.abs()
    } else {
        -a.abs()
    }
}

/// The eigenvalues of an upper Hessenberg matrix by the implicit
/// double-shift QR iteration, deflating from the bottom.
#[inline(always)]
fn quasi_triangular(a: &mut [f64], n: usize) -> Option<Vec<(f64, f64)>> {
    let mut out = vec![(0.0, 0.0); n];
    // The norm that stands in for a zero diagonal in the deflation test.
    let mut norm = 0.0;
    for i in 0..n {
        norm += a[i * n + i.saturating_sub(1)..(i + 1) * n].iter().map(|v| v.abs()).sum::<f64>();
    }
    // `hi` is the last row still undetermined; `shift` the exceptional
    // shifts' sum taken out of the diagonal so far.
    let mut hi = n;
    let mut shift = 0.0;
    while hi > 0 {
        let e = hi - 1;
        let mut sweeps = 0;
        loop {
            // The active window's first row: above it the subdiagonal
            // entry is negligible.
            let mut lo = e;
            while lo > 0 {
                let mut s = a[(lo - 1) * n + lo - 1].abs() + a[lo * n + lo].abs();
                if s == 0.0 {
                    s = norm;
                }
                if a[lo * n + lo - 1].abs() + s == s {
                    a[lo * n + lo - 1] = 0.0;
                    break;
                }
                lo -= 1;
            }
            let mut x = a[e * n + e];
            if lo == e {
                // A real eigenvalue deflates.
                out[e] = (x + shift, 0.0);
                hi -= 1;
                break;
            }
            let mut y = a[(e - 1) * n + e - 1];
            let mut w = a[e * n + e - 1] * a[(e - 1) * n + e];
            if lo == e - 1 {
                // A 2 x 2 block deflates: two real eigenvalues or a pair.
                let p = 0.5 * (y - x);
                let q = p * p + w;
                let z = q.abs().sqrt();
                x += shift;
                if q >= 0.0 {
                    let z = p + with_sign(z, p);
                    out[e - 1] = (x + z, 0.0);
                    out[e] = (if z != 0.0 { x - w / z } else { x + z }, 0.0);
                } else {
                    out[e - 1] = (x + p, z);
                    out[e] = (x + p, -z);
                }
                hi -= 2;
                break;
            }
            if sweeps == MAX_SWEEPS {
                return None;
            }
            if sweeps > 0 && sweeps % 10 == 0 {
                // An exceptional shift, against a cycle (taken out of the
                // whole diagonal still undetermined, as `shift` is added
                // to every eigenvalue deflated from here on).
                shift += x;
                for i in 0..=e {
                    a[i * n + i] -= x;
                }
                let s = a[e * n + e - 1].abs() + a[(e - 1) * n + e - 2].abs();
                x = 0.75 * s;
                y = x;
                w = -0.4375 * s * s;
            }
            sweeps += 1;
            sweep(a, n, lo, e, x, y, w);
        }
    }
    Some(out)
}

/// One double-shift sweep on the window `lo..=e`, with shifts the roots of
/// `z^2 - (x + y) z + (x y - w)`: the bulge is started where two
/// consecutive subdiagonal entries are small enough (row `m`), and chased
/// down by 3 x 3 Householder reflections.
#[inline(always)]
fn sweep(a: &mut [f64], n: usize, lo: usize, e: usize, x: f64, y: f64, w: f64) {
    let at = |i: usize, j: usize| i * n + j;
    let (mut p, mut q, mut r);
    let mut m = e - 2;
    loop {
        let z = a[at(m, m)];
        let (r0, s0) = (x - z, y - z);
        p = (r0 * s0 - w) / a[at(m + 1, m)] + a[at(m, m + 1)];
        q = a[at(m + 1, m + 1)] - z - r0 - s0;
        r = a[at(m + 2, m + 1)];
        let s = p.abs() + q.abs() + r.abs();
        (p, q, r) = (p / s, q / s, r / s);
        if m == lo {
            break;
        }
        let u = a[at(m, m - 1)].abs() * (q.abs() + r.abs());
        let v = p.abs() * (a[at(m - 1, m - 1)].abs() + z.abs() + a[at(m + 1, m + 1)].abs());
        if u + v == v {
            break;
        }
        m -= 1;
    }
    for i in m + 2..=e {
        a[at(i, i - 2)] = 0.0;
        if i != m + 2 {
            a[at(i, i - 3)] = 0.0;
        }
    }
    for k in m..e {
        let last = k + 1 == e;
        if k != m {
            p = a[at(k, k - 1)];
            q = a[at(k + 1, k - 1)];
            r = if last { 0.0 } else { a[at(k + 2, k - 1)] };
            let scale = p.abs() + q.abs() + r.abs();
            if scale == 0.0 {
                continue;
            }
            (p, q, r) = (p / scale, q / scale, r / scale);
            let s = with_sign((p * p + q * q + r * r).sqrt(), p);
            a[at(k, k - 1)] = -s * scale;
            reflect(a, n, k, lo, e, last, p, q, r, s);
        } else {
            let s = with_sign((p * p + q * q + r * r).sqrt(), p);
            if s == 0.0 {
                continue;
            }
            if lo != m {
                a[at(k, k - 1)] = -a[at(k, k - 1)];
            }
            reflect(a, n, k, lo, e, last, p, q, r, s);
        }
    }
}

/// Apply the reflection of the vector `(p, q, r)` (length `s`) to rows
/// `k..k + 3` (columns `k..=e`) and columns `k..k + 3` (rows `lo..`), only
/// two of each at the window's end (`last`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn reflect(a: &mut [f64], n: usize, k: usize, lo: usize, e: usize, last: bool, p: f64, q: f64, r: f64, s: f64) {
    let p = p + s;
    let (x, y, z) = (p / s, q / s, r / s);
    let (q, r) = (q / p, r / p);
    // Rows.
    let (head, tail) = a.split_at_mut((k + 1) * n);
    let row_k = &mut head[k * n + k..k * n + e + 1];
    if last {
        let row_1 = &mut tail[k..e + 1];
        for (a0, a1) in row_k.iter_mut().zip(row_1.iter_mut()) {
            let t = *a0 + q * *a1;
            *a1 -= t * y;
            *a0 -= t * x;
        }
    } else {
        let (row_1, row_2) = tail.split_at_mut(n);
        let (row_1, row_2) = (&mut row_1[k..e + 1], &mut row_2[k..e + 1]);
        for ((a0, a1), a2) in row_k.iter_mut().zip(row_1.iter_mut()).zip(row_2.iter_mut()) {
            let t = *a0 + q * *a1 + r * *a2;
            *a2 -= t * z;
            *a1 -= t * y;
            *a0 -= t * x;
        }
    }
    // Columns.
    let end = e.min(k + 3);
    for row in a[lo * n..(end + 1) * n].chunks_exact_mut(n) {
        if last {
            let t = x * row[k] + y * row[k + 1];
            row[k + 1] -= t * q;
            row[k] -= t;
        } else {
            let t = x * row[k] + y * row[k + 1] + z * row[k + 2];
            row[k + 2] -= t * r;
            row[k + 1] -= t * q;
            row[k] -= t;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;
    use rand::{Rng, SeedableRng};

    /// The eigenvalues of a matrix given by nalgebra (column-major).
    fn of(m: &DMatrix<f64>) -> Vec<(f64, f64)> {
        let n = m.nrows();
        eigenvalues(&mut m.transpose().as_slice().to_vec(), n).expect("converges")
    }

    /// The largest distance from each of `got` to a distinct one of
    /// `want` (matched greedily, nearest first).
    fn mismatch(got: &[(f64, f64)], want: &[(f64, f64)]) -> f64 {
        assert_eq!(got.len(), want.len());
        let mut free: Vec<(f64, f64)> = want.to_vec();
        let mut worst: f64 = 0.0;
        for g in got {
            let (k, d) = free
                .iter()
                .map(|w| (g.0 - w.0).hypot(g.1 - w.1))
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .expect("one left");
            worst = worst.max(d);
            free.swap_remove(k);
        }
        worst
    }

    /// [`with_known_eigenvalues`], moduli 0.1 to 1.5 (some outside the
    /// unit circle), from `seed`.
    fn built(n: usize, seed: u64) -> (DMatrix<f64>, Vec<(f64, f64)>) {
        with_known_eigenvalues(n, 0.1..1.5, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed))
    }

    #[test]
    fn the_eigenvalues_a_matrix_was_built_with_are_found() {
        for (n, seed) in [(1, 1), (2, 2), (3, 3), (4, 4), (7, 5), (40, 6), (112, 7), (113, 8)] {
            let (m, want) = built(n, seed);
            let d = mismatch(&of(&m), &want);
            assert!(d < 1e-11, "n {n}: eigenvalues off by {d:e}");
            let rho = spectral_radius(m.as_slice(), n).unwrap();
            let rho_want = want.iter().map(|w| w.0.hypot(w.1)).fold(0.0, f64::max);
            assert!((rho - rho_want).abs() < 1e-11, "n {n}: radius {rho} against {rho_want}");
        }
    }

    #[test]
    fn the_vector_builds_give_the_portable_builds_bits() {
        let bits = |e: &[(f64, f64)]| e.iter().map(|(a, b)| (a.to_bits(), b.to_bits())).collect::<Vec<_>>();
        for (n, seed) in [(7, 21), (112, 22), (113, 23)] {
            let (m, _) = built(n, seed);
            let portable = eigenvalues_impl(&mut m.as_slice().to_vec(), n).unwrap();
            assert_eq!(bits(&eigenvalues(&mut m.as_slice().to_vec(), n).unwrap()), bits(&portable));
            #[cfg(target_arch = "x86_64")]
            {
                if std::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2, checked just above.
                    let e = unsafe { eigenvalues_avx2(&mut m.as_slice().to_vec(), n) }.unwrap();
                    assert_eq!(bits(&e), bits(&portable));
                }
                if std::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports AVX-512F, checked just above.
                    let e = unsafe { eigenvalues_avx512(&mut m.as_slice().to_vec(), n) }.unwrap();
                    assert_eq!(bits(&e), bits(&portable));
                }
            }
        }
    }

    #[test]
    fn on_random_dense_matrices_they_are_nalgebras() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for n in [3, 5, 8, 13, 21, 34, 55, 89] {
            let m = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
            let lib: Vec<(f64, f64)> = m.clone().complex_eigenvalues().iter().map(|z| (z.re, z.im)).collect();
            let d = mismatch(&of(&m), &lib);
            assert!(d < 1e-10 * n as f64, "n {n}: {d:e} from nalgebra's");
        }
    }

    #[test]
    fn rows_and_columns_scaled_far_apart_leave_the_eigenvalues_alone() {
        // D A D^-1 with D's entries from 2^-20 to 2^20: balancing undoes
        // the scaling, and the eigenvalues are A's.
        let (a, want) = built(24, 9);
        let n = a.nrows();
        let d: Vec<f64> = (0..n).map(|i| 2f64.powi(40 * i as i32 / (n as i32 - 1) - 20)).collect();
        let scaled = DMatrix::from_fn(n, n, |i, j| d[i] * a[(i, j)] / d[j]);
        let dist = mismatch(&of(&scaled), &want);
        assert!(dist < 1e-10, "{dist:e}");
    }

    #[test]
    fn a_jordan_block_gives_its_eigenvalue_to_the_cube_root_of_rounding() {
        // A defective eigenvalue (0.5, three times) is only determined to
        // about eps^(1/3) = 6e-6: the iteration must still converge there.
        let mut m = DMatrix::<f64>::zeros(5, 5);
        for i in 0..3 {
            m[(i, i)] = 0.5;
        }
        m[(0, 1)] = 1.0;
        m[(1, 2)] = 1.0;
        (m[(3, 3)], m[(4, 4)], m[(3, 4)]) = (-0.25, 0.75, 2.0);
        let (s, _) = built(5, 10);
        let inv = s.clone().try_inverse().unwrap();
        let a = &s * m * inv;
        let d = mismatch(&of(&a), &[(0.5, 0.0), (0.5, 0.0), (0.5, 0.0), (-0.25, 0.0), (0.75, 0.0)]);
        assert!(d < 1e-4, "{d:e}");
    }

    #[test]
    fn trivial_and_unusable_matrices() {
        assert_eq!(eigenvalues(&mut [], 0), Some(vec![]));
        assert_eq!(eigenvalues(&mut [3.0], 1), Some(vec![(3.0, 0.0)]));
        let zero = eigenvalues(&mut [0.0; 16], 4).unwrap();
        assert!(zero.iter().all(|&(re, im)| re == 0.0 && im == 0.0), "{zero:?}");
        // The identity's radius is exactly 1; a rotation by 90 degrees has i, -i.
        let id = DMatrix::<f64>::identity(6, 6);
        assert_eq!(spectral_radius(id.as_slice(), 6), Some(1.0));
        let mut rot = [0.0, -1.0, 1.0, 0.0];
        let mut ev = eigenvalues(&mut rot, 2).unwrap();
        ev.sort_by(|a, b| a.1.total_cmp(&b.1));
        assert_eq!(ev, vec![(0.0, -1.0), (0.0, 1.0)]);
        let mut bad = [1.0, f64::NAN, 0.0, 1.0];
        assert_eq!(eigenvalues(&mut bad, 2), None);
        assert_eq!(spectral_radius(&[f64::INFINITY, 0.0, 0.0, 1.0], 2), None);
    }
}
