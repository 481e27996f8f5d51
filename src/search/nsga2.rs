//! NSGA-II (Deb, Pratap, Agarwal and Meyarivan 2002): a multi-objective
//! search over the scene's objectives, all maximised. Each generation makes
//! P offspring from binary tournaments (lower front first, then the larger
//! crowding distance), by uniform crossover and the per-bit mutation of
//! AFPO, and keeps the best P of parents and offspring: whole fronts in
//! order, the last one cut by crowding distance. Ties are broken by birth
//! order, so a generation depends on the random stream alone.

use super::{mutate, Algorithm, AlgorithmKind, Member};
use crate::scene::genome::Genome;
use crate::scene::Scene;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::cmp::Ordering;

/// Whether `a` dominates `b`: no worse in every objective (maximised) and
/// better in one.
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    let mut better = false;
    for (x, y) in a.iter().zip(b) {
        if x < y {
            return false;
        }
        better |= x > y;
    }
    better
}

/// The fronts of `points` (indices), the non-dominated first: the fast
/// non-dominated sort. Each front lists its points in index order.
pub fn fronts(points: &[Vec<f64>]) -> Vec<Vec<usize>> {
    let n = points.len();
    let mut dominated_by = vec![0usize; n];
    let mut dominating: Vec<Vec<usize>> = vec![Vec::new(); n];
    for i in 0..n {
        for j in i + 1..n {
            if dominates(&points[i], &points[j]) {
                dominating[i].push(j);
                dominated_by[j] += 1;
            } else if dominates(&points[j], &points[i]) {
                dominating[j].push(i);
                dominated_by[i] += 1;
            }
        }
    }
    let mut out = Vec::new();
    let mut current: Vec<usize> = (0..n).filter(|&i| dominated_by[i] == 0).collect();
    while !current.is_empty() {
        let mut next = Vec::new();
        for &i in &current {
            for &j in &dominating[i] {
                dominated_by[j] -= 1;
                if dominated_by[j] == 0 {
                    next.push(j);
                }
            }
        }
        next.sort_unstable();
        out.push(std::mem::take(&mut current));
        current = next;
    }
    out
}

/// The crowding distance of each point of `front` (same order): per
/// objective, the gap between its two neighbours in that objective over the
/// objective's range on the front, summed; the extremes of each objective
/// get infinity.
// `m` is an objective, the second index of every point read.
#[allow(clippy::needless_range_loop)]
pub fn crowding(points: &[Vec<f64>], front: &[usize]) -> Vec<f64> {
    let n = front.len();
    let mut d = vec![0.0; n];
    let objectives = front.first().map_or(0, |&i| points[i].len());
    for m in 0..objectives {
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| points[front[a]][m].total_cmp(&points[front[b]][m]).then(front[a].cmp(&front[b])));
        let (lo, hi) = (points[front[order[0]]][m], points[front[order[n - 1]]][m]);
        d[order[0]] = f64::INFINITY;
        d[order[n - 1]] = f64::INFINITY;
        let range = hi - lo;
        if range > 0.0 {
            for k in 1..n.saturating_sub(1) {
                let gap = points[front[order[k + 1]]][m] - points[front[order[k - 1]]][m];
                d[order[k]] += gap / range;
            }
        }
    }
    d
}

/// Each member's front (0 is the non-dominated one) and crowding distance.
pub fn rank(pop: &[Member]) -> Vec<(usize, f64)> {
    let points: Vec<Vec<f64>> = pop.iter().map(|m| m.objectives.clone()).collect();
    let mut out = vec![(0, 0.0); pop.len()];
    for (r, front) in fronts(&points).iter().enumerate() {
        for (&i, c) in front.iter().zip(crowding(&points, front)) {
            out[i] = (r, c);
        }
    }
    out
}

/// The order of the crowded comparison: the lower front, then the larger
/// crowding distance, then the earlier birth.
fn crowded(a: (usize, f64, u64), b: (usize, f64, u64)) -> Ordering {
    a.0.cmp(&b.0).then(b.1.total_cmp(&a.1)).then(a.2.cmp(&b.2))
}

/// NSGA-II's settings.
#[derive(Debug, Clone)]
pub struct Nsga2 {
    /// Population size P.
    pub population: usize,
    /// Per-bit mutation probability.
    pub mutation_rate: f64,
    /// Probability that an offspring is a uniform crossover of its two
    /// parents rather than a copy of the first (before mutation). Scenes
    /// that fix the number of zeros use no crossover, which would change
    /// the count.
    pub crossover: f64,
}

impl Nsga2 {
    /// NSGA-II with the usual crossover probability for bit strings, 0.9.
    pub fn new(population: usize, mutation_rate: f64) -> Nsga2 {
        Nsga2 { population, mutation_rate, crossover: 0.9 }
    }
}

impl Algorithm for Nsga2 {
    fn initial(&self, scene: &Scene, rng: &mut ChaCha8Rng, next_id: &mut u64) -> Vec<Member> {
        (0..self.population).map(|_| Member::fresh(Genome::random(scene, rng).to_string(), 0, next_id)).collect()
    }

    fn expand(&self, scene: &Scene, pop: &[Member], rng: &mut ChaCha8Rng, next_id: &mut u64) -> Vec<Member> {
        let ranked = rank(pop);
        let key = |i: usize| (ranked[i].0, ranked[i].1, pop[i].id);
        let tournament = |rng: &mut ChaCha8Rng| {
            let (a, b) = (rng.random_range(0..pop.len()), rng.random_range(0..pop.len()));
            if crowded(key(a), key(b)) == Ordering::Greater {
                b
            } else {
                a
            }
        };
        let mut all = pop.to_vec();
        for _ in 0..self.population {
            let (a, b) = (tournament(rng), tournament(rng));
            let pa = Genome::parse(&pop[a].genome, scene).expect("population genomes are valid");
            let mut bits = pa.bits.clone();
            if scene.genome.zeros.is_none() && rng.random::<f64>() < self.crossover {
                let pb = Genome::parse(&pop[b].genome, scene).expect("population genomes are valid");
                for (x, y) in bits.iter_mut().zip(&pb.bits) {
                    if rng.random::<bool>() {
                        *x = *y;
                    }
                }
            }
            let child = mutate(
                scene,
                &Genome { bits, sizes: pa.sizes.clone(), ports: pa.ports.clone() },
                self.mutation_rate,
                rng,
            );
            all.push(Member::fresh(child.to_string(), 0, next_id));
        }
        all
    }

    fn contract(&self, c: Vec<Member>, _rng: &mut ChaCha8Rng) -> Vec<Member> {
        let ranked = rank(&c);
        let mut order: Vec<usize> = (0..c.len()).collect();
        order.sort_by(|&a, &b| crowded((ranked[a].0, ranked[a].1, c[a].id), (ranked[b].0, ranked[b].1, c[b].id)));
        order.truncate(self.population);
        order.sort_unstable();
        order.into_iter().map(|i| c[i].clone()).collect()
    }

    fn kind(&self) -> AlgorithmKind {
        AlgorithmKind::Nsga2
    }

    fn multi_objective(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn pts(v: &[[f64; 2]]) -> Vec<Vec<f64>> {
        v.iter().map(|p| p.to_vec()).collect()
    }

    #[test]
    fn the_sort_finds_hand_made_fronts() {
        // Three staircases, maximised: (4,1) (3,2) (1,4) / (3,1) (2,2) (1,3)
        // / (1,1); a duplicate of a front-0 point is in front 0 too.
        let p = pts(&[[1.0, 1.0], [3.0, 2.0], [2.0, 2.0], [4.0, 1.0], [1.0, 3.0], [1.0, 4.0], [3.0, 1.0], [3.0, 2.0]]);
        assert_eq!(fronts(&p), vec![vec![1, 3, 5, 7], vec![2, 4, 6], vec![0]]);
        assert!(dominates(&[2.0, 2.0], &[2.0, 1.0]) && !dominates(&[2.0, 2.0], &[2.0, 2.0]));
        assert!(!dominates(&[3.0, 1.0], &[1.0, 3.0]) && !dominates(&[1.0, 3.0], &[3.0, 1.0]));
    }

    #[test]
    fn crowding_is_the_normalised_gap_between_neighbours() {
        // A front on the line x + y = 10 at x = 0, 1, 4, 10: the extremes
        // are infinite; x = 1 has neighbours 0 and 4 in both objectives,
        // a gap of 4 over a range of 10 in each: 0.8; x = 4, 1 and 10: 1.8.
        let p = pts(&[[4.0, 6.0], [0.0, 10.0], [10.0, 0.0], [1.0, 9.0]]);
        let d = crowding(&p, &[0, 1, 2, 3]);
        assert_eq!(d[1], f64::INFINITY);
        assert_eq!(d[2], f64::INFINITY);
        assert!((d[3] - 0.8).abs() < 1e-12, "{}", d[3]);
        assert!((d[0] - 1.8).abs() < 1e-12, "{}", d[0]);
        // Two points are both extremes; one point alone is too.
        assert_eq!(crowding(&p, &[0, 3]), vec![f64::INFINITY; 2]);
        assert_eq!(crowding(&p, &[2]), vec![f64::INFINITY]);
    }

    /// LOTZ (leading ones, trailing zeros) on `n` bits: its Pareto front is
    /// the n + 1 strings 1^i 0^(n-i), with objectives (i, n - i).
    fn lotz(bits: &[u8]) -> Vec<f64> {
        let lead = bits.iter().take_while(|&&b| b == 1).count();
        let trail = bits.iter().rev().take_while(|&&b| b == 0).count();
        vec![lead as f64, trail as f64]
    }

    #[test]
    fn nsga2_finds_the_whole_front_of_a_known_two_objective_problem() {
        let mut scene = Scene::load("and-mass").unwrap().scene;
        scene.lattice.rows = 4;
        scene.lattice.columns = 5;
        scene.ports.output = 17;
        scene.genome.example = None;
        let n = 20;
        let algo = Nsga2::new(30, 1.0 / n as f64);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut next_id = 0;
        let score = |ms: &mut Vec<Member>| {
            for m in ms.iter_mut() {
                let g = Genome::parse(&m.genome, &scene).unwrap();
                m.objectives = lotz(&g.bits);
                m.fitness = m.objectives[0];
            }
        };
        let mut pop = algo.initial(&scene, &mut rng, &mut next_id);
        score(&mut pop);
        let front_of = |pop: &[Member]| {
            let mut f: Vec<Vec<f64>> =
                pop.iter().map(|m| m.objectives.clone()).filter(|o| o[0] + o[1] == n as f64).collect();
            f.sort_by(|a, b| a[0].total_cmp(&b[0]));
            f.dedup();
            f
        };
        let mut generations = 0;
        while front_of(&pop).len() < n + 1 && generations < 2000 {
            let mut c = algo.expand(&scene, &pop, &mut rng, &mut next_id);
            score(&mut c);
            pop = algo.contract(c, &mut rng);
            generations += 1;
        }
        eprintln!("LOTZ front of {} points found in {generations} generations", n + 1);
        assert_eq!(front_of(&pop).len(), n + 1, "after {generations} generations");
        // The whole front is kept: every member on it is non-dominated.
        let ranked = rank(&pop);
        assert!(pop.iter().zip(&ranked).all(|(m, r)| (m.objectives[0] + m.objectives[1] == n as f64) == (r.0 == 0)));
    }
}
