//! The pairs of points closer than a cutoff, found through a grid of cells
//! (a cell list): linear in the number of points, where checking every
//! pair is quadratic. The contact search builds its lists with it.

use crate::physics::system::Boundary;

/// Call `f(i, j)` for every pair `i < j` of the points `(x[i], y[i])` whose
/// separation (the minimum image in a periodic x) is below `cutoff` in both
/// coordinates, each pair once, in no particular order; `f` makes the
/// exact test. Positions need not lie in the box (a periodic x is wrapped
/// into it for the binning). The grid has cells at least `cutoff` wide and
/// at most about two per point, so that a point far from the others (or
/// one that is not finite) makes the cells coarser, never the grid larger.
pub fn close_pairs(x: &[f64], y: &[f64], b: &Boundary, cutoff: f64, mut f: impl FnMut(usize, usize)) {
    let n = x.len().min(y.len());
    if n < 2 {
        return;
    }
    let max_cells = 2 * n;
    let periodic = b.periodic_x && b.lx > 0.0;
    let (x0, width) = if periodic { (0.0, b.lx) } else { span(&x[..n]) };
    let (y0, height) = span(&y[..n]);
    let count = |extent: f64| {
        let c = (extent / cutoff).floor();
        if c >= 1.0 {
            (c as usize).min(max_cells)
        } else {
            1
        }
    };
    let mut nx = count(width);
    // A periodic row of one or two cells would meet the same cell twice
    // among a cell's neighbours: one column then.
    if periodic && nx < 3 {
        nx = 1;
    }
    let ny = count(height).min((max_cells / nx).max(1));
    let (wx, wy) = (width / nx as f64, height / ny as f64);
    let index = |v: f64, origin: f64, w: f64, cells: usize| -> usize {
        let c = ((v - origin) / w).floor();
        if c >= 1.0 {
            (c as usize).min(cells - 1)
        } else {
            0
        }
    };
    let cell_of = |i: usize| {
        let xi = if periodic { x[i].rem_euclid(b.lx) } else { x[i] };
        (index(xi, x0, wx, nx), index(y[i], y0, wy, ny))
    };
    // Counting sort of the points by cell.
    let cells = nx * ny;
    let mut start = vec![0usize; cells + 1];
    let mut at = Vec::with_capacity(n);
    for i in 0..n {
        let (cx, cy) = cell_of(i);
        let c = cy * nx + cx;
        at.push((cx, cy));
        start[c + 1] += 1;
    }
    for c in 0..cells {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut order = vec![0usize; n];
    for (i, &(cx, cy)) in at.iter().enumerate() {
        let c = cy * nx + cx;
        order[fill[c]] = i;
        fill[c] += 1;
    }
    let (xs, ys) = (offsets(nx), offsets(ny));
    for (i, &(cx, cy)) in at.iter().enumerate() {
        for &dy in ys {
            let Some(ny_) = neighbour(cy, dy, ny, false) else { continue };
            for &dx in xs {
                let Some(nx_) = neighbour(cx, dx, nx, periodic) else { continue };
                let c = ny_ * nx + nx_;
                for &j in &order[start[c]..start[c + 1]] {
                    if j > i {
                        f(i, j);
                    }
                }
            }
        }
    }
}

/// The offsets to a cell's neighbours along an axis of `cells` cells:
/// itself alone, the other one of two, or both sides.
fn offsets(cells: usize) -> &'static [isize] {
    match cells {
        1 => &[0],
        2 => &[0, 1],
        _ => &[-1, 0, 1],
    }
}

/// The cell `c + d` of `cells`, wrapped when periodic, `None` past an edge.
/// With two cells, the offsets are 0 and 1 and the second is the other
/// cell from either.
fn neighbour(c: usize, d: isize, cells: usize, periodic: bool) -> Option<usize> {
    if cells == 2 {
        return Some((c + d as usize) % 2);
    }
    let k = c as isize + d;
    if periodic {
        Some(k.rem_euclid(cells as isize) as usize)
    } else if k < 0 || k >= cells as isize {
        None
    } else {
        Some(k as usize)
    }
}

/// The smallest finite value and the extent above it (0 and 0 when none is
/// finite).
fn span(v: &[f64]) -> (f64, f64) {
    let finite = v.iter().copied().filter(|a| a.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), a| (lo.min(a), hi.max(a)));
    if lo <= hi {
        (lo, hi - lo)
    } else {
        (0.0, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Every pair within the cutoff, by brute force.
    fn brute(x: &[f64], y: &[f64], b: &Boundary, c: f64) -> Vec<(usize, usize)> {
        let mut v = Vec::new();
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                let (dx, dy) = (b.wrap(x[j] - x[i]), y[j] - y[i]);
                if dx * dx + dy * dy < c * c {
                    v.push((i, j));
                }
            }
        }
        v
    }

    fn found(x: &[f64], y: &[f64], b: &Boundary, c: f64) -> Vec<(usize, usize)> {
        let mut v = Vec::new();
        close_pairs(x, y, b, c, |i, j| {
            let (dx, dy) = (b.wrap(x[j] - x[i]), y[j] - y[i]);
            if dx * dx + dy * dy < c * c {
                v.push((i, j));
            }
        });
        let len = v.len();
        v.sort_unstable();
        v.dedup();
        assert_eq!(v.len(), len, "a pair was offered twice");
        v
    }

    #[test]
    fn the_cell_list_finds_exactly_the_pairs_brute_force_finds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // Boxes from one cell column (narrower than three cutoffs) to many,
        // periodic or not, points inside the box and travelled out of it.
        for (lx, periodic, n, spread) in [
            (1.0, true, 200, 1.0),
            (0.25, true, 40, 1.0),
            (0.5, true, 60, 1.0),
            (2.0, false, 300, 1.0),
            (0.7, true, 100, 3.0),
            (3.0, false, 5, 1.0),
        ] {
            let b = Boundary { lx, ly: 1.0, periodic_x: periodic };
            let x: Vec<f64> = (0..n).map(|_| rng.random_range(-0.5..1.5) * lx * spread).collect();
            let y: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
            for c in [0.05, 0.11, 0.3] {
                assert_eq!(found(&x, &y, &b, c), brute(&x, &y, &b, c), "lx {lx}, periodic {periodic}, cutoff {c}");
            }
        }
    }

    #[test]
    fn a_point_far_away_or_not_finite_keeps_the_grid_small_and_the_pairs_right() {
        let b = Boundary { lx: 1.0, ly: 1.0, periodic_x: false };
        let mut x: Vec<f64> = (0..50).map(|i| (i % 10) as f64 * 0.1).collect();
        let mut y: Vec<f64> = (0..50).map(|i| (i / 10) as f64 * 0.1).collect();
        x[7] = 1e300;
        y[9] = f64::NAN;
        x[11] = f64::INFINITY;
        assert_eq!(found(&x, &y, &b, 0.15), brute(&x, &y, &b, 0.15));
        assert!(!found(&x, &y, &b, 0.15).is_empty());
    }
}
