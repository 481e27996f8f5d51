//! What the viewer draws, worked out apart from Rerun: the contact network
//! of a frame, each disk's response at the drive frequency, the plots drawn
//! in 2D views (axes, ticks, a log scale), colour maps and the truth table.
//! Everything here is plain data, so that it is tested without a viewer
//! and logged the same way by a live run and a replay.

use crate::scene::PairRule;

/// An RGBA colour.
pub type Rgba = [u8; 4];

/// Colour of a disk of material bit 0.
pub const LIGHT: Rgba = [250, 200, 90, 255];
/// Colour of a disk of material bit 1.
pub const HEAVY: Rgba = [60, 80, 150, 255];
/// Colour of the inputs' marks and plots.
pub const INPUT: [Rgba; 2] = [[220, 30, 30, 255], [230, 140, 30, 255]];
/// Colour of the bias disks' marks and plots.
pub const BIAS: Rgba = [150, 60, 200, 255];
/// Colour of the output's mark and plot.
pub const OUTPUT: Rgba = [0, 170, 0, 255];
/// Colours of the further outputs' plots (greens apart from the first's).
pub const MORE_OUTPUTS: [Rgba; 3] = [[0, 110, 90, 255], [120, 190, 40, 255], [0, 90, 30, 255]];
/// Colour of axes drawn in 2D views.
pub const INK: Rgba = [200, 200, 200, 255];
/// Colour of text drawn in 2D views (on the viewer's light label boxes).
pub const TEXT: Rgba = [25, 25, 25, 255];
/// Colour of the drive-frequency marker.
pub const DRIVE: Rgba = [230, 40, 40, 255];

/// A contact between two disks in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// The disks.
    pub i: usize,
    /// The other disk.
    pub j: usize,
    /// The overlap `d - r` (positive).
    pub overlap: f64,
    /// The contact's stiffness.
    pub k: f64,
    /// Whether the contact crosses the periodic side of the box.
    pub wrapped: bool,
    /// The separation `p_j - p_i` (minimum image).
    pub dx: f64,
    /// The separation, y.
    pub dy: f64,
}

/// The disks' contacts: what the network needs of a packing.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Contacts {
    /// Disk radii.
    pub radius: Vec<f64>,
    /// Disk stiffnesses.
    pub stiffness: Vec<f64>,
    /// How two stiffnesses combine.
    pub pair_rule: Option<PairRule>,
    /// Box width.
    pub lx: f64,
    /// Whether x is periodic.
    pub periodic_x: bool,
}

impl Contacts {
    /// The contacts of the disks at `pos` (every pair; the packings drawn
    /// have tens to hundreds of disks, and the network is drawn once).
    pub fn of(&self, pos: &[[f32; 2]]) -> Vec<Contact> {
        let n = pos.len().min(self.radius.len());
        let rule = self.pair_rule.unwrap_or(PairRule::Series);
        let mut out = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                let raw = f64::from(pos[j][0]) - f64::from(pos[i][0]);
                let dx = if self.periodic_x && self.lx > 0.0 { raw - (raw / self.lx).round() * self.lx } else { raw };
                let dy = f64::from(pos[j][1]) - f64::from(pos[i][1]);
                let d = self.radius[i] + self.radius[j];
                let r2 = dx * dx + dy * dy;
                if r2 < d * d {
                    let k = match self.stiffness.get(i).zip(self.stiffness.get(j)) {
                        Some((&a, &b)) => rule.combine(a, b),
                        None => 1.0,
                    };
                    out.push(Contact { i, j, overlap: d - r2.sqrt(), k, wrapped: dx != raw, dx, dy });
                }
            }
        }
        out
    }
}

/// The segments that draw contact `c` between the drawn positions `a` (of
/// `i`) and `b` (of `j`): the whole segment, or for a contact across the
/// periodic side a half from each disk towards the other's image.
pub fn contact_segments(c: &Contact, a: [f32; 2], b: [f32; 2]) -> impl Iterator<Item = [[f32; 2]; 2]> {
    let (hx, hy) = (0.5 * c.dx as f32, 0.5 * c.dy as f32);
    let segs = if c.wrapped { [[a, [a[0] + hx, a[1] + hy]], [b, [b[0] - hx, b[1] - hy]]] } else { [[a, b], [a, b]] };
    segs.into_iter().take(if c.wrapped { 2 } else { 1 })
}

/// Each disk's response at the drive frequency: the least-squares fit
/// `u(t) = A sin(omega t + phase) + c` of its displacement along the drive
/// over the last whole drive periods of the second half of the frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Response {
    /// Amplitude `A` per disk.
    pub amplitude: Vec<f64>,
    /// Phase per disk (radians, relative to the drive `sin(omega t)`).
    pub phase: Vec<f64>,
}

/// Fit [`Response`] to `n` disks' displacements `u(k, i)` sampled at `times`.
pub fn response(times: &[f64], n: usize, omega: f64, u: impl Fn(usize, usize) -> f64) -> Response {
    let len = times.len();
    if len < 4 || n == 0 || omega.is_nan() || omega <= 0.0 {
        return Response { amplitude: vec![0.0; n], phase: vec![0.0; n] };
    }
    let period = 2.0 * std::f64::consts::PI / omega;
    let (t_end, t_half) = (times[len - 1], times[len / 2]);
    let periods = ((t_end - t_half) / period).floor().max(1.0);
    let t0 = t_end - periods * period;
    let ks: Vec<usize> = (0..len).filter(|&k| times[k] > t0 - 1e-12 * period).collect();
    // Normal equations of the basis (sin, cos, 1), the same for every disk.
    let basis: Vec<[f64; 3]> = ks.iter().map(|&k| [(omega * times[k]).sin(), (omega * times[k]).cos(), 1.0]).collect();
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for b in &basis {
        let b = nalgebra::Vector3::from(*b);
        m += b * b.transpose();
    }
    let Some(inv) = m.try_inverse() else {
        return Response { amplitude: vec![0.0; n], phase: vec![0.0; n] };
    };
    let mut out = Response { amplitude: Vec::with_capacity(n), phase: Vec::with_capacity(n) };
    for i in 0..n {
        let mut rhs = [0.0; 3];
        for (b, &k) in basis.iter().zip(&ks) {
            let u = u(k, i);
            rhs[0] += b[0] * u;
            rhs[1] += b[1] * u;
            rhs[2] += u;
        }
        let c = inv * nalgebra::Vector3::from(rhs);
        // a sin + b cos = A sin(wt + phase): A cos(phase) = a, A sin(phase) = b.
        out.amplitude.push(c[0].hypot(c[1]));
        out.phase.push(c[1].atan2(c[0]));
    }
    out
}

/// A colour map from 0 to 1 (viridis, by its end and three inner points).
pub fn colour_map(s: f64) -> Rgba {
    const STOPS: [[f64; 3]; 5] =
        [[68.0, 1.0, 84.0], [59.0, 82.0, 139.0], [33.0, 145.0, 140.0], [94.0, 201.0, 98.0], [253.0, 231.0, 37.0]];
    let s = if s.is_finite() { s.clamp(0.0, 1.0) } else { 0.0 } * (STOPS.len() - 1) as f64;
    let k = (s.floor() as usize).min(STOPS.len() - 2);
    let f = s - k as f64;
    let c = |a: usize| (STOPS[k][a] + f * (STOPS[k + 1][a] - STOPS[k][a])).round() as u8;
    [c(0), c(1), c(2), 255]
}

/// Decades of the response colour scale: `|u| / A` from `10^-DECADES` to 1.
pub const RESPONSE_DECADES: f64 = 3.0;

/// The colour of a response `ratio = |u| / A` on the log scale of [`RESPONSE_DECADES`].
pub fn response_colour(ratio: f64) -> Rgba {
    let s = if ratio > 0.0 { 1.0 + ratio.log10() / RESPONSE_DECADES } else { 0.0 };
    colour_map(s)
}

/// The colour of a contact of stiffness `k` between the smallest and the
/// largest contact stiffness of the material, `lo` and `hi`: grey for
/// soft, red for stiff, on a log scale.
pub fn stiffness_colour(k: f64, lo: f64, hi: f64) -> Rgba {
    let s = if hi > lo && k > 0.0 { ((k / lo).ln() / (hi / lo).ln()).clamp(0.0, 1.0) } else { 0.0 };
    let mix = |a: f64, b: f64| (a + s * (b - a)).round() as u8;
    [mix(150.0, 200.0), mix(150.0, 40.0), mix(150.0, 40.0), 255]
}

/// A plot's axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// Its name, drawn beside it.
    pub name: String,
    /// Lower end (data units).
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Logarithmic (both ends positive).
    pub log: bool,
}

impl Axis {
    /// A linear axis over `lo..hi` (widened when empty).
    pub fn linear(name: &str, lo: f64, hi: f64) -> Axis {
        let (lo, hi) = if hi > lo { (lo, hi) } else { (lo - 0.5, lo + 0.5) };
        Axis { name: name.into(), lo, hi, log: false }
    }

    /// A log axis over whole decades around `lo..hi`.
    pub fn log(name: &str, lo: f64, hi: f64) -> Axis {
        let hi = if hi > 0.0 { hi } else { 1.0 };
        let lo = if lo > 0.0 && lo < hi { lo } else { hi * 1e-6 };
        let (lo, hi) = (10f64.powf(lo.log10().floor()), 10f64.powf(hi.log10().ceil()));
        let hi = if hi > lo { hi } else { lo * 10.0 };
        Axis { name: name.into(), lo, hi, log: true }
    }

    /// Where `v` falls, from 0 at `lo` to 1 at `hi` (clamped).
    pub fn fraction(&self, v: f64) -> f64 {
        let f = if self.log {
            if v > 0.0 {
                (v / self.lo).log10() / (self.hi / self.lo).log10()
            } else {
                0.0
            }
        } else {
            (v - self.lo) / (self.hi - self.lo)
        };
        if f.is_finite() {
            f.clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// Tick values and their labels: decades on a log axis, 1, 2 or 5
    /// times a power of ten on a linear one (about five ticks).
    pub fn ticks(&self) -> Vec<(f64, String)> {
        if self.log {
            let (a, b) = (self.lo.log10().round() as i32, self.hi.log10().round() as i32);
            let step = ((b - a) / 6 + 1).max(1);
            return (a..=b).step_by(step as usize).map(|e| (10f64.powi(e), format!("1e{e}"))).collect();
        }
        let span = self.hi - self.lo;
        let raw = span / 5.0;
        let p = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * p).find(|&s| s >= raw).unwrap_or(10.0 * p);
        let first = (self.lo / step).ceil() as i64;
        let last = (self.hi / step + 1e-9).floor() as i64;
        let decimals = (-step.log10().floor()).max(0.0) as usize;
        (first..=last).map(|k| k as f64 * step).map(|v| (v, format!("{v:.decimals$}"))).collect()
    }
}

/// A plot drawn in a 2D view: a box of `width` x `height` view units with
/// its lower left corner at the origin.
#[derive(Debug, Clone, PartialEq)]
pub struct Plot {
    /// Horizontal axis.
    pub x: Axis,
    /// Vertical axis.
    pub y: Axis,
    /// Width in view units.
    pub width: f64,
    /// Height in view units.
    pub height: f64,
}

/// Lines and labels in view units.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sketch {
    /// Polylines.
    pub strips: Vec<Vec<[f32; 2]>>,
    /// Text anchored at a point.
    pub labels: Vec<([f32; 2], String)>,
}

impl Plot {
    /// The view position of the data point `(x, y)`.
    pub fn at(&self, x: f64, y: f64) -> [f32; 2] {
        [(self.x.fraction(x) * self.width) as f32, (self.y.fraction(y) * self.height) as f32]
    }

    /// The axes: their lines, ticks, tick labels and names.
    pub fn axes(&self) -> Sketch {
        let (w, h) = (self.width as f32, self.height as f32);
        let t = 0.02 * h.min(w);
        let mut s = Sketch { strips: vec![vec![[0.0, h], [0.0, 0.0], [w, 0.0]]], labels: Vec::new() };
        for (v, label) in self.x.ticks() {
            let [px, _] = self.at(v, self.y.lo);
            s.strips.push(vec![[px, 0.0], [px, -t]]);
            s.labels.push(([px, -3.0 * t], label));
        }
        for (v, label) in self.y.ticks() {
            let [_, py] = self.at(self.x.lo, v);
            s.strips.push(vec![[0.0, py], [-t, py]]);
            s.labels.push(([-6.0 * t, py], label));
        }
        s.labels.push(([0.5 * w, -7.0 * t], self.x.name.clone()));
        s.labels.push(([0.0, h + 6.0 * t], self.y.name.clone()));
        s
    }
}

/// The modes whose shapes are drawn, by role: the mode nearest the drive
/// frequency, the mode below the band gap and the one above it (without
/// a gap, the lowest and the highest mode). Each role names a mode index
/// into `frequencies` (the same mode may fill two roles); none without modes.
pub fn picked_modes(frequencies: &[f64], gap: Option<(f64, f64, f64)>, omega: f64) -> Vec<(&'static str, usize)> {
    let nearest = |w: f64| {
        (0..frequencies.len()).min_by(|&a, &b| (frequencies[a] - w).abs().total_cmp(&(frequencies[b] - w).abs()))
    };
    let Some(drive) = nearest(omega) else { return Vec::new() };
    let (low, high) = match gap {
        Some((_, lo, hi)) => (nearest(lo).unwrap_or(0), nearest(hi).unwrap_or(0)),
        None => (0, frequencies.len() - 1),
    };
    vec![(MODE_ROLES[0], drive), (MODE_ROLES[1], low), (MODE_ROLES[2], high)]
}

/// The roles of [`picked_modes`], as entity names.
pub const MODE_ROLES: [&str; 3] = ["near_drive", "below_gap", "above_gap"];

/// One row of the truth table: a case, its inputs and its gain.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthRow {
    /// The case label ("11", "10", "01").
    pub label: String,
    /// The gain at each drive frequency.
    pub gains: Vec<f64>,
    /// With the steady estimator, how the case's steady state was found
    /// (its status and the gain's error estimate).
    pub steady: Option<String>,
}

/// The truth table and the fitness terms, as Markdown.
pub fn truth_table(
    scene: &str,
    genome: &str,
    rows: &[TruthRow],
    fitness: (&str, f64),
    band_gap: Option<(f64, f64, f64)>,
    drive: &[f64],
) -> String {
    let omegas: Vec<String> = drive.iter().map(|w| format!("{w:.4}")).collect();
    let mut s = format!("**{scene}** · genome `{genome}` · drive ω = {}\n\n", omegas.join(" + "));
    let several = drive.len() > 1;
    let head: Vec<String> =
        if several { omegas.iter().map(|w| format!("gain at ω = {w}")).collect() } else { vec!["output gain".into()] };
    // One column per input (A, B, ...), as many as the labels have digits.
    let inputs = rows.iter().map(|r| r.label.len()).max().unwrap_or(2).clamp(1, 8);
    let names: Vec<String> = (0..inputs).map(|k| format!("input {}", (b'A' + k as u8) as char)).collect();
    let steady = rows.iter().any(|r| r.steady.is_some());
    let last = if steady { " steady state |" } else { "" };
    s.push_str(&format!("| {} | case | {} |{last}\n|", names.join(" | "), head.join(" | ")));
    s.push_str(&":-:|".repeat(inputs + 1));
    s.push_str(&"--:|".repeat(head.len()));
    if steady {
        s.push_str(":--|");
    }
    s.push('\n');
    for r in rows {
        let bits: Vec<String> = (0..inputs).map(|k| r.label.chars().nth(k).unwrap_or('?').to_string()).collect();
        let g: Vec<String> = r.gains.iter().map(|g| format!("{g:.6}")).collect();
        let how = if steady { format!(" {} |", r.steady.as_deref().unwrap_or("")) } else { String::new() };
        s.push_str(&format!("| {} | G{} | {} |{how}\n", bits.join(" | "), r.label, g.join(" | ")));
    }
    s.push('\n');
    for (j, w) in omegas.iter().enumerate() {
        let g = |l: &str| rows.iter().find(|r| r.label == l).and_then(|r| r.gains.get(j).copied());
        let Some((g11, g10, g01)) = g("11").zip(g("10")).zip(g("01")).map(|((a, b), c)| (a, b, c)) else {
            continue;
        };
        let at = if several { format!(" at ω = {w}") } else { String::new() };
        let mean = 0.5 * (g10 + g01);
        s.push_str(&format!(
            "AND-ness{at} = G11 / ((G10 + G01)/2) = {g11:.6} / {mean:.6} = **{:.4}**\n\n",
            crate::evaluate::fitness::and_ness(g11, g10, g01)
        ));
        s.push_str(&format!(
            "XOR-ness{at} = ((G10 + G01)/2) / G11 = {mean:.6} / {g11:.6} = **{:.4}**\n\n",
            crate::evaluate::fitness::xor_ness(g11, g10, g01)
        ));
    }
    if let Some((w, lo, hi)) = band_gap {
        s.push_str(&format!("band gap {w:.4}: from {lo:.4} to {hi:.4}\n\n"));
    }
    s.push_str(&format!("fitness ({}) = **{:.6}**\n", fitness.0, fitness.1));
    if rows.iter().any(|r| r.steady.as_deref().is_some_and(|h| h.starts_with("aperiodic"))) {
        s.push_str("\n(an aperiodic case's gain is known within its error bar: the fitness is the lowest value the bars allow)\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contacts_are_the_overlapping_pairs_with_their_overlap_and_stiffness() {
        let c = Contacts {
            radius: vec![0.5; 3],
            stiffness: vec![1.0, 10.0, 10.0],
            pair_rule: Some(PairRule::Series),
            lx: 3.0,
            periodic_x: true,
        };
        // 0 and 1 overlap by 0.1; 1 and 2 are apart; 2 touches 0 across the side.
        let pos = [[0.2f32, 0.0], [1.1, 0.0], [2.4, 0.0]];
        let got = c.of(&pos);
        assert_eq!(contact_segments(&got[0], pos[0], pos[1]).count(), 1);
        assert_eq!(got.len(), 2, "{got:?}");
        assert_eq!((got[0].i, got[0].j, got[0].wrapped), (0, 1, false));
        assert!((got[0].overlap - 0.1).abs() < 1e-6);
        assert!((got[0].k - 10.0 / 11.0).abs() < 1e-12);
        assert_eq!((got[1].i, got[1].j, got[1].wrapped), (0, 2, true));
        assert!((got[1].overlap - 0.2).abs() < 1e-6, "{}", got[1].overlap);
        assert!((got[1].dx + 0.8).abs() < 1e-6);
        assert_eq!(got[1].k, 10.0 / 11.0);
        // Drawn as two halves towards each other's image.
        let seg: Vec<_> = contact_segments(&got[1], pos[0], pos[2]).collect();
        assert_eq!(seg.len(), 2);
        assert!((seg[0][1][0] - (0.2 - 0.4)).abs() < 1e-6 && (seg[1][1][0] - (2.4 + 0.4)).abs() < 1e-6);
        let open = Contacts { periodic_x: false, ..c };
        assert_eq!(open.of(&pos).len(), 1);
    }

    #[test]
    fn the_response_fit_recovers_a_sinusoid_and_its_phase() {
        let omega = 2.7;
        let times: Vec<f64> = (0..3000).map(|k| k as f64 * 0.0137).collect();
        let amp = [1e-3, 2e-5, 0.0];
        let ph = [0.3, -2.0, 0.0];
        let r = response(&times, 3, omega, |k, i| amp[i] * (omega * times[k] + ph[i]).sin() + 0.05 * i as f64);
        for i in 0..2 {
            assert!((r.amplitude[i] - amp[i]).abs() < 1e-12 * amp[0], "{i}: {}", r.amplitude[i]);
            assert!((r.phase[i] - ph[i]).abs() < 1e-8, "{i}: {}", r.phase[i]);
        }
        assert!(r.amplitude[2] < 1e-15);
    }

    #[test]
    fn axes_map_their_ends_and_tick_at_round_values() {
        let x = Axis::linear("omega", 0.0, 13.0);
        assert_eq!(x.fraction(0.0), 0.0);
        assert_eq!(x.fraction(13.0), 1.0);
        let ticks: Vec<f64> = x.ticks().iter().map(|t| t.0).collect();
        assert_eq!(ticks, vec![0.0, 5.0, 10.0]);
        let y = Axis::log("|X|", 3e-7, 0.02);
        assert_eq!((y.lo, y.hi), (1e-7, 0.1));
        assert!((y.fraction(1e-4) - 0.5).abs() < 1e-12);
        assert_eq!(y.ticks().first().unwrap().1, "1e-7");
        let p = Plot { x, y, width: 2.0, height: 1.0 };
        assert_eq!(p.at(13.0, 0.1), [2.0, 1.0]);
        assert_eq!(p.at(-1.0, 0.0), [0.0, 0.0]);
    }

    #[test]
    fn picked_modes_are_the_gap_edges_and_the_nearest_to_the_drive() {
        let f = [1.0, 2.0, 3.0, 6.0, 7.0];
        let got = picked_modes(&f, Some((3.0, 3.0, 6.0)), 6.8);
        assert_eq!(got, vec![("near_drive", 4), ("below_gap", 2), ("above_gap", 3)]);
        assert_eq!(picked_modes(&f, None, 2.2), vec![("near_drive", 1), ("below_gap", 0), ("above_gap", 4)]);
        assert!(picked_modes(&[], None, 1.0).is_empty());
    }

    #[test]
    fn the_truth_table_shows_each_case_and_the_paper_fitness_terms() {
        let rows = [
            TruthRow { label: "11".into(), gains: vec![0.4], steady: None },
            TruthRow { label: "10".into(), gains: vec![0.1], steady: None },
            TruthRow { label: "01".into(), gains: vec![0.3], steady: None },
        ];
        let t = truth_table("and-mass", "0101", &rows, ("and-ness", 2.0), Some((1.0, 2.0, 3.0)), &[2.5]);
        assert!(t.contains("| 1 | 0 | G10 | 0.100000 |"), "{t}");
        assert!(t.contains("= **2.0000**"), "{t}");
        assert!(t.contains("= **0.5000**"), "{t}");
        assert!(t.contains("band gap 1.0000"), "{t}");
        // With two drive frequencies: a column and the gates at each.
        let rows = [
            TruthRow { label: "11".into(), gains: vec![0.4, 0.1], steady: None },
            TruthRow { label: "10".into(), gains: vec![0.1, 0.2], steady: None },
            TruthRow { label: "01".into(), gains: vec![0.3, 0.2], steady: None },
        ];
        let t = truth_table("two", "0101", &rows, ("and-ness", 2.0), None, &[7.0, 10.5]);
        assert!(t.contains("drive ω = 7.0000 + 10.5000"), "{t}");
        assert!(t.contains("| 1 | 0 | G10 | 0.100000 | 0.200000 |"), "{t}");
        assert!(
            t.contains("XOR-ness at ω = 10.5000 = ((G10 + G01)/2) / G11 = 0.200000 / 0.100000 = **2.0000**"),
            "{t}"
        );
        // In steady state: each case's status and error bar, and the rule
        // of the fitness where a case is aperiodic (only then).
        let steady = |s: &str| Some(s.to_string());
        let mut rows = [
            TruthRow { label: "11".into(), gains: vec![0.4], steady: steady("aperiodic ± 1.0e-2") },
            TruthRow { label: "10".into(), gains: vec![0.1], steady: steady("periodic ± 2.5e-8") },
            TruthRow { label: "01".into(), gains: vec![0.3], steady: steady("periodic") },
        ];
        let t = truth_table("s", "0101", &rows, ("and-ness", 1.9), None, &[7.0]);
        assert!(t.contains("| output gain | steady state |\n|:-:|:-:|:-:|--:|:--|"), "{t}");
        assert!(t.contains("| 1 | 1 | G11 | 0.400000 | aperiodic ± 1.0e-2 |"), "{t}");
        assert!(t.contains("lowest value the bars allow"), "{t}");
        rows[0].steady = steady("periodic");
        assert!(!truth_table("s", "0101", &rows, ("and-ness", 2.0), None, &[7.0]).contains("bars allow"));
    }

    #[test]
    fn colour_scales_run_from_end_to_end() {
        assert_eq!(colour_map(0.0), [68, 1, 84, 255]);
        assert_eq!(colour_map(1.0), [253, 231, 37, 255]);
        assert_eq!(colour_map(f64::NAN), colour_map(0.0));
        assert_eq!(response_colour(1.0), colour_map(1.0));
        assert_eq!(response_colour(1e-3), colour_map(0.0));
        assert_eq!(response_colour(0.0), colour_map(0.0));
        assert_eq!(stiffness_colour(1.0, 1.0, 10.0), [150, 150, 150, 255]);
        assert_eq!(stiffness_colour(10.0, 1.0, 10.0), [200, 40, 40, 255]);
    }
}
