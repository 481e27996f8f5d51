//! Eigenvalues of a symmetric band matrix, for the modes of large packings.
//!
//! A packing's Hessian couples only disks in contact, so with the disks
//! numbered along the lattice (or by reverse Cuthill-McKee, whichever is
//! narrower) it is a band matrix whose half-bandwidth `b` is about two rows
//! of degrees of freedom. Givens rotations with bulge chasing (Schwarz's
//! algorithm, the one of LAPACK's `dsbtrd`) reduce it to tridiagonal form
//! in about `6 n^2 b` operations, and the implicit QL iteration with
//! Wilkinson's shift takes the tridiagonal's eigenvalues in `O(n^2)`.
//!
//! Written here because no library in reach does this job: nalgebra has
//! only the dense solver, `4/3 n^3` and level-2 bound, 19.3 s for the
//! eigenvalues of a 40 x 40 lattice (3,200 degrees of freedom) on one
//! thread; faer's dense solver took 6 s but picks its SIMD kernels by the
//! CPU at run time, so its last bits (and a band-gap fitness) could differ
//! between machines; LAPACK's `dsbev` needs a system library. This code is
//! plain scalar `f64` arithmetic with no fused operations and no libm
//! calls but `sqrt` (exactly rounded), so it gives the same bits on every
//! CPU. `bench scaling --modes` measures it (the figures are in the README).

use crate::error::Error;

/// A symmetric `n x n` matrix that is zero beyond `b` off the diagonal,
/// stored by the columns of its lower band with one more diagonal for the
/// bulge the reduction chases.
#[derive(Debug, Clone)]
pub struct SymBand {
    n: usize,
    b: usize,
    /// Entry `(i, j)`, `j <= i <= j + b + 1`, is `data[j * (b + 2) + i - j]`.
    data: Vec<f64>,
}

impl SymBand {
    /// The zero matrix of order `n` and half-bandwidth `b`.
    pub fn zeros(n: usize, b: usize) -> Self {
        SymBand { n, b, data: vec![0.0; n * (b + 2)] }
    }

    /// The order.
    pub fn order(&self) -> usize {
        self.n
    }

    /// The half-bandwidth.
    pub fn bandwidth(&self) -> usize {
        self.b
    }

    fn at(&self, i: usize, j: usize) -> usize {
        debug_assert!(j <= i && i - j <= self.b + 1 && i < self.n);
        j * (self.b + 2) + (i - j)
    }

    /// Entry `(i, j)` (either triangle); zero outside the band.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        if i - j > self.b {
            return 0.0;
        }
        self.data[self.at(i, j)]
    }

    /// Add `v` to entries `(i, j)` and `(j, i)` (once if `i == j`).
    ///
    /// # Panics
    /// If `(i, j)` is outside the band: the caller sizes the band.
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        assert!(i - j <= self.b && i < self.n, "({i}, {j}) is outside a band of {}", self.b);
        let k = self.at(i, j);
        self.data[k] += v;
    }

    /// An orthogonally similar tridiagonal matrix: its diagonal and its
    /// subdiagonal (`n - 1` entries).
    pub fn tridiagonal(mut self) -> (Vec<f64>, Vec<f64>) {
        let n = self.n;
        for m in (2..=self.b.min(n.saturating_sub(1))).rev() {
            // Zero the m-th subdiagonal, left to right: entry (j + m, j)
            // by a rotation of rows and columns j + m - 1 and j + m, whose
            // bulge at (j + 2m, j + m - 1) is chased down m rows at a time.
            for j in 0..n - m {
                let (mut col, mut p) = (j, j + m - 1);
                loop {
                    let (ia, ib) = (self.at(p, col), self.at(p + 1, col));
                    let (a, b) = (self.data[ia], self.data[ib]);
                    if b == 0.0 {
                        break;
                    }
                    let r = (a * a + b * b).sqrt();
                    let (c, s) = (a / r, b / r);
                    self.data[ia] = r;
                    self.data[ib] = 0.0;
                    self.rotate(p, col, m, c, s);
                    if p + m + 1 >= n {
                        break;
                    }
                    col = p;
                    p += m;
                }
            }
        }
        let diag = (0..n).map(|i| self.data[self.at(i, i)]).collect();
        let sub = (1..n).map(|i| self.data[self.at(i, i - 1)]).collect();
        (diag, sub)
    }

    /// Apply the rotation `[c s; -s c]` to rows and columns `p, p + 1`
    /// (entries left of column `col + 1` are zero or done; those below
    /// reach row `p + m + 1`, the new bulge).
    fn rotate(&mut self, p: usize, col: usize, m: usize, c: f64, s: f64) {
        let q = p + 1;
        // Rows p and q left of the diagonal: adjacent in each column.
        for k in col + 1..p {
            let i0 = self.at(p, k);
            let (x, y) = (self.data[i0], self.data[i0 + 1]);
            self.data[i0] = c * x + s * y;
            self.data[i0 + 1] = c * y - s * x;
        }
        let (ipp, iqp, iqq) = (self.at(p, p), self.at(q, p), self.at(q, q));
        let (app, aqp, aqq) = (self.data[ipp], self.data[iqp], self.data[iqq]);
        let (cc, ss, cs) = (c * c, s * s, c * s);
        self.data[ipp] = cc * app + 2.0 * cs * aqp + ss * aqq;
        self.data[iqq] = ss * app - 2.0 * cs * aqp + cc * aqq;
        self.data[iqp] = (cc - ss) * aqp + cs * (aqq - app);
        // Columns p and q below the block: two contiguous runs.
        let last = (p + m + 1).min(self.n - 1);
        if last < q + 1 {
            return;
        }
        let (i0, i1) = (self.at(q + 1, p), self.at(q + 1, q));
        let len = last - q;
        let (head, tail) = self.data.split_at_mut(i1);
        for (x, y) in head[i0..i0 + len].iter_mut().zip(&mut tail[..len]) {
            let (a, b) = (*x, *y);
            *x = c * a + s * b;
            *y = c * b - s * a;
        }
    }

    /// All eigenvalues, ascending.
    pub fn eigenvalues(self) -> Result<Vec<f64>, Error> {
        let (mut d, mut e) = self.tridiagonal();
        tridiagonal_eigenvalues(&mut d, &mut e)?;
        d.sort_by(f64::total_cmp);
        Ok(d)
    }
}

/// Overwrite `d` with the eigenvalues (unordered) of the symmetric
/// tridiagonal matrix with diagonal `d` and subdiagonal `e` (`d.len() - 1`
/// entries; destroyed): the implicit QL iteration with Wilkinson's shift.
pub fn tridiagonal_eigenvalues(d: &mut [f64], e: &mut Vec<f64>) -> Result<(), Error> {
    let n = d.len();
    if n == 0 {
        return Ok(());
    }
    if let Some(v) = d.iter().chain(e.iter()).find(|v| !v.is_finite()) {
        return Err(Error::Numerical {
            context: "modes".into(),
            message: format!("the matrix holds {v}; its eigenvalues would be meaningless"),
        });
    }
    e.resize(n, 0.0);
    e[n - 1] = 0.0;
    /// Sweeps allowed per eigenvalue; a handful is usual (cubic convergence).
    const MAX_SWEEPS: usize = 60;
    for l in 0..n {
        let mut sweeps = 0;
        loop {
            // The first negligible coupling at or after l ends the block.
            let mut m = l;
            while m + 1 < n && e[m].abs() > f64::EPSILON * (d[m].abs() + d[m + 1].abs()) {
                m += 1;
            }
            if m == l {
                break;
            }
            sweeps += 1;
            if sweeps > MAX_SWEEPS {
                return Err(Error::Numerical {
                    context: "modes".into(),
                    message: format!(
                        "the tridiagonal eigenvalue iteration did not converge for eigenvalue {l} of {n} \
                        in {MAX_SWEEPS} sweeps"
                    ),
                });
            }
            // Wilkinson's shift from the leading 2 x 2 block.
            let g0 = (d[l + 1] - d[l]) / (2.0 * e[l]);
            let r0 = (g0 * g0 + 1.0).sqrt();
            let mut g = d[m] - d[l] + e[l] / (g0 + r0.copysign(g0));
            let (mut s, mut c, mut p) = (1.0f64, 1.0f64, 0.0f64);
            let mut split = false;
            for i in (l..m).rev() {
                let f = s * e[i];
                let b = c * e[i];
                let r = (f * f + g * g).sqrt();
                e[i + 1] = r;
                if r == 0.0 {
                    // The block splits: deflate and search again.
                    d[i + 1] -= p;
                    e[m] = 0.0;
                    split = true;
                    break;
                }
                s = f / r;
                c = g / r;
                let h = d[i + 1] - p;
                let t = (d[i] - h) * s + 2.0 * c * b;
                p = s * t;
                d[i + 1] = h + p;
                g = c * t - b;
            }
            if !split {
                d[l] -= p;
                e[l] = g;
                e[m] = 0.0;
            }
        }
    }
    Ok(())
}

/// A numbering of `n` nodes, connected by `edges`, that keeps connected
/// nodes close: reverse Cuthill-McKee from a pseudo-peripheral node of each
/// component (ties broken by degree, then index, so it is deterministic).
/// `order[k]` is the node numbered `k`.
pub fn reverse_cuthill_mckee(n: usize, edges: &[(usize, usize)]) -> Vec<usize> {
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &(i, j) in edges {
        if i != j {
            adj[i].push(j);
            adj[j].push(i);
        }
    }
    for a in adj.iter_mut() {
        a.sort_unstable();
        a.dedup();
    }
    let degree: Vec<usize> = adj.iter().map(Vec::len).collect();
    for a in adj.iter_mut() {
        a.sort_by_key(|&v| (degree[v], v));
    }
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    // Breadth-first levels from `s` over unseen nodes: (last level, depth).
    let levels = |s: usize, seen: &[bool]| -> (Vec<usize>, usize) {
        let mut mark = seen.to_vec();
        mark[s] = true;
        let (mut level, mut depth) = (vec![s], 0);
        loop {
            let mut next = Vec::new();
            for &u in &level {
                for &v in &adj[u] {
                    if !mark[v] {
                        mark[v] = true;
                        next.push(v);
                    }
                }
            }
            if next.is_empty() {
                return (level, depth);
            }
            level = next;
            depth += 1;
        }
    };
    let mut starts: Vec<usize> = (0..n).collect();
    starts.sort_by_key(|&v| (degree[v], v));
    for s0 in starts {
        if seen[s0] {
            continue;
        }
        // A pseudo-peripheral start (George and Liu): move to a node of
        // least degree in the last level while the depth grows.
        let (mut start, (mut last, mut depth)) = (s0, levels(s0, &seen));
        loop {
            let far = *last.iter().min_by_key(|&&v| (degree[v], v)).expect("a level is never empty");
            let (l2, d2) = levels(far, &seen);
            if d2 <= depth {
                break;
            }
            (start, last, depth) = (far, l2, d2);
        }
        let first = order.len();
        seen[start] = true;
        order.push(start);
        let mut k = first;
        while k < order.len() {
            let u = order[k];
            for &v in &adj[u] {
                if !seen[v] {
                    seen[v] = true;
                    order.push(v);
                }
            }
            k += 1;
        }
    }
    order.reverse();
    order
}

/// The largest `|pos[i] - pos[j]|` over `edges` (0 without edges).
pub fn spread(pos: &[usize], edges: &[(usize, usize)]) -> usize {
    edges.iter().map(|&(i, j)| pos[i].abs_diff(pos[j])).max().unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn dense(a: &SymBand) -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_fn(a.order(), a.order(), |i, j| a.get(i, j))
    }

    fn sorted(v: impl Iterator<Item = f64>) -> Vec<f64> {
        let mut v: Vec<f64> = v.collect();
        v.sort_by(f64::total_cmp);
        v
    }

    proptest! {
        #[test]
        fn band_eigenvalues_equal_the_dense_solver(
            n in 1usize..40,
            b in 1usize..12,
            entries in proptest::collection::vec(-1.0f64..1.0, 40 * 13),
            zeros in proptest::collection::vec(0.0f64..1.0, 40 * 13),
        ) {
            let b = b.min(n.max(2) - 1).max(1);
            let mut a = SymBand::zeros(n, b);
            let mut k = 0;
            for j in 0..n {
                for i in j..(j + b + 1).min(n) {
                    // Some exact zeros, as a packing's Hessian has.
                    if zeros[k] > 0.3 {
                        a.add(i, j, entries[k]);
                    }
                    k += 1;
                }
            }
            let want = sorted(dense(&a).symmetric_eigenvalues().iter().copied());
            let scale = want.iter().fold(1e-300f64, |m, v| m.max(v.abs()));
            let got = a.eigenvalues().unwrap();
            prop_assert_eq!(got.len(), n);
            for (g, w) in got.iter().zip(&want) {
                prop_assert!((g - w).abs() <= 1e-12 * scale, "{} vs {} (scale {})", g, w, scale);
            }
        }

        #[test]
        fn the_reduction_keeps_the_trace_and_the_frobenius_norm(
            n in 2usize..30,
            b in 1usize..8,
            entries in proptest::collection::vec(-1.0f64..1.0, 30 * 9),
        ) {
            let b = b.min(n - 1);
            let mut a = SymBand::zeros(n, b);
            let mut k = 0;
            for j in 0..n {
                for i in j..(j + b + 1).min(n) {
                    a.add(i, j, entries[k]);
                    k += 1;
                }
            }
            let m = dense(&a);
            let (trace, frob) = (m.trace(), m.norm_squared());
            let (d, e) = a.tridiagonal();
            let t: f64 = d.iter().sum();
            let f: f64 = d.iter().map(|v| v * v).sum::<f64>() + 2.0 * e.iter().map(|v| v * v).sum::<f64>();
            prop_assert!((t - trace).abs() <= 1e-12 * (1.0 + trace.abs() + frob.sqrt()));
            prop_assert!((f - frob).abs() <= 1e-12 * (1.0 + frob));
        }
    }

    #[test]
    fn a_chain_of_springs_has_its_analytic_spectrum() {
        // Fixed ends: eigenvalues 2 - 2 cos(pi k / (n + 1)), here as a
        // pentadiagonal matrix (the chain's square, eigenvalues squared).
        let n = 50;
        let mut t = SymBand::zeros(n, 1);
        for i in 0..n {
            t.add(i, i, 2.0);
            if i + 1 < n {
                t.add(i + 1, i, -1.0);
            }
        }
        let mut sq = SymBand::zeros(n, 2);
        for i in 0..n {
            for j in i..(i + 3).min(n) {
                let v: f64 = (0..n).map(|k| t.get(i, k) * t.get(k, j)).sum();
                sq.add(j, i, v);
            }
        }
        let got = sq.eigenvalues().unwrap();
        let want =
            sorted((1..=n).map(|k| (2.0 - 2.0 * (std::f64::consts::PI * k as f64 / (n + 1) as f64).cos()).powi(2)));
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-13 * 16.0, "{g} vs {w}");
        }
    }

    #[test]
    fn a_non_finite_matrix_is_an_error_not_a_hang() {
        let mut a = SymBand::zeros(4, 1);
        for i in 0..4 {
            a.add(i, i, 1.0);
        }
        a.add(1, 0, f64::NAN);
        assert!(a.eigenvalues().is_err());
    }

    #[test]
    fn reverse_cuthill_mckee_narrows_a_shuffled_grid() {
        // A 6 x 20 grid numbered in a scrambled order: the band of the
        // scrambled numbering is wide, RCM's about one short side.
        let (r, c) = (6usize, 20usize);
        let scramble = |v: usize| (v * 37) % (r * c);
        let mut edges = Vec::new();
        for i in 0..r {
            for j in 0..c {
                let v = i * c + j;
                if j + 1 < c {
                    edges.push((scramble(v), scramble(v + 1)));
                }
                if i + 1 < r {
                    edges.push((scramble(v), scramble(v + c)));
                }
            }
        }
        let order = reverse_cuthill_mckee(r * c, &edges);
        let mut pos = vec![usize::MAX; r * c];
        for (k, &v) in order.iter().enumerate() {
            pos[v] = k;
        }
        assert!(pos.iter().all(|&p| p < r * c), "a permutation");
        let identity: Vec<usize> = (0..r * c).collect();
        assert!(spread(&identity, &edges) > 50);
        assert!(spread(&pos, &edges) <= r + 1, "spread {}", spread(&pos, &edges));
    }

    #[test]
    fn isolated_nodes_are_numbered_too() {
        let order = reverse_cuthill_mckee(5, &[(1, 3)]);
        let mut s = order.clone();
        s.sort_unstable();
        assert_eq!(s, vec![0, 1, 2, 3, 4]);
    }
}
