//! Figures as SVG (plotters) and PNG (the SVG rasterised by resvg).

use crate::error::Error;
use crate::io;
use crate::scene::Case;
use crate::search::{DesignFile, GenerationLog, RandomSummary, Record};
use plotters::prelude::*;
use std::path::Path;

type Svg<'a> = SVGBackend<'a>;

fn draw_err<E: std::fmt::Debug>(what: &str) -> impl Fn(E) -> Error + '_ {
    move |e| Error::Invalid(format!("drawing {what}: {e:?}"))
}

/// The series colours, one per replicate or case (eight: a 3-input
/// scene's seven cases, or a bias scene's four, each their own).
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Write `svg` as `stem.svg` and its rendering as `stem.png`.
pub fn save(dir: &Path, stem: &str, svg: &str) -> Result<(), Error> {
    io::write_atomic(&dir.join(format!("{stem}.svg")), svg.as_bytes())?;
    let png = rasterize(svg).map_err(|m| Error::Invalid(format!("{stem}.svg: {m}")))?;
    io::write_atomic(&dir.join(format!("{stem}.png")), &png)
}

/// Render an SVG to PNG bytes with the system's fonts.
pub fn rasterize(svg: &str) -> Result<Vec<u8>, String> {
    let mut opt = resvg::usvg::Options::default();
    let db = opt.fontdb_mut();
    db.load_system_fonts();
    // Map the generic family the figures use to a font this machine has.
    let families: Vec<String> = db.faces().flat_map(|f| f.families.iter().map(|(n, _)| n.clone())).collect();
    let pick = ["DejaVu Sans", "Liberation Sans", "Noto Sans", "FreeSans", "Arial", "Helvetica"]
        .iter()
        .find(|want| families.iter().any(|f| f == *want))
        .map(|s| s.to_string())
        .or_else(|| families.iter().find(|f| f.contains("Sans")).cloned())
        .or_else(|| families.first().cloned());
    if let Some(f) = pick {
        db.set_sans_serif_family(f);
    }
    let tree = resvg::usvg::Tree::from_str(svg, &opt).map_err(|e| e.to_string())?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).ok_or("empty image")?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pixmap.as_mut());
    pixmap.encode_png().map_err(|e| e.to_string())
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Draw a chart's legend at `pos`.
pub(crate) fn legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
    what: &str,
) -> Result<(), Error>
where
    DB: DrawingBackend + 'a,
    CT: plotters::coord::CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(draw_err(what))
}

/// Histogram of fitness values with the mean marked.
pub fn histogram(values: &[f64], title: &str, xlabel: &str, mean: f64) -> Result<String, Error> {
    let mut svg = String::new();
    {
        let root = Svg::with_string(&mut svg, (800, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err("histogram"))?;
        let bins = 60usize;
        // Wide tails: the axis covers up to the 99.5th percentile, larger values fall in the last bin.
        let mut sorted: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        sorted.sort_by(f64::total_cmp);
        let lo = sorted.first().copied().unwrap_or(0.0);
        let hi = sorted
            .get(((sorted.len() as f64 * 0.995) as usize).min(sorted.len().saturating_sub(1)))
            .copied()
            .unwrap_or(1.0);
        let hi = if hi > lo { hi } else { lo + 1.0 };
        let w = (hi - lo) / bins as f64;
        let mut counts = vec![0usize; bins];
        for v in &sorted {
            counts[(((v - lo) / w) as usize).min(bins - 1)] += 1;
        }
        let top = counts.iter().copied().max().unwrap_or(1) as f64 * 1.1;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, 0.0..top)
            .map_err(draw_err("histogram"))?;
        chart.configure_mesh().x_desc(xlabel).y_desc("samples").draw().map_err(draw_err("histogram"))?;
        chart
            .draw_series(counts.iter().enumerate().map(|(k, &c)| {
                let x0 = lo + k as f64 * w;
                Rectangle::new([(x0, 0.0), (x0 + w, c as f64)], RGBColor(70, 110, 180).filled())
            }))
            .map_err(draw_err("histogram"))?;
        chart
            .draw_series(LineSeries::new(vec![(mean, 0.0), (mean, top)], RED.stroke_width(2)))
            .map_err(draw_err("histogram"))?
            .label(format!("mean {mean:.4}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
        legend(&mut chart, SeriesLabelPosition::UpperRight, "histogram")?;
        root.present().map_err(draw_err("histogram"))?;
    }
    Ok(svg)
}

/// The random-search histogram into `dir/histogram.{svg,png}`.
pub fn random_histogram(dir: &Path, records: &[Record], s: &RandomSummary) -> Result<(), Error> {
    let values: Vec<f64> = records.iter().map(|r| r.fitness).collect();
    let title = format!("{}: random search, {} samples", s.scene, s.stats.count);
    save(dir, "histogram", &histogram(&values, &title, &s.fitness, s.stats.mean)?)
}

/// Fitness over generations: each replicate's best (thin) and the mean of
/// the replicates' bests (thick), and the mean population fitness (dashed).
pub fn fitness_curves(logs: &[Vec<GenerationLog>], title: &str, ylabel: &str) -> Result<String, Error> {
    let mut svg = String::new();
    {
        let root = Svg::with_string(&mut svg, (800, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err("fitness"))?;
        let gens = logs.iter().map(|l| l.len()).max().unwrap_or(1).max(2);
        let (_, hi) = range(logs.iter().flatten().map(|l| l.best_fitness));
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..(gens - 1) as f64, 0.0..hi)
            .map_err(draw_err("fitness"))?;
        chart.configure_mesh().x_desc("generation").y_desc(ylabel).draw().map_err(draw_err("fitness"))?;
        let palette = PALETTE;
        for (r, log) in logs.iter().enumerate() {
            let c = palette[r % palette.len()];
            chart
                .draw_series(LineSeries::new(
                    log.iter().map(|l| (l.generation as f64, l.best_fitness)),
                    c.stroke_width(1),
                ))
                .map_err(draw_err("fitness"))?
                .label(format!("replicate {r} best"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
            let mean = chart
                .draw_series(DashedLineSeries::new(
                    log.iter().map(|l| (l.generation as f64, l.mean_fitness)),
                    4,
                    4,
                    c.mix(0.5).stroke_width(1),
                ))
                .map_err(draw_err("fitness"))?;
            if r == 0 {
                mean.label("population mean (dashed)")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.mix(0.5)));
            }
        }
        let mean: Vec<(f64, f64)> = (0..gens)
            .filter_map(|g| {
                let v: Vec<f64> = logs.iter().filter_map(|l| l.get(g)).map(|l| l.best_fitness).collect();
                (!v.is_empty()).then(|| (g as f64, v.iter().sum::<f64>() / v.len() as f64))
            })
            .collect();
        chart
            .draw_series(LineSeries::new(mean, BLACK.stroke_width(3)))
            .map_err(draw_err("fitness"))?
            .label("mean of the replicates' bests")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(3)));
        legend(&mut chart, SeriesLabelPosition::LowerRight, "fitness")?;
        root.present().map_err(draw_err("fitness"))?;
    }
    Ok(svg)
}

/// Pareto fronts of a multi-objective run, objective `a` against `b`:
/// each replicate's final front (points joined in order of `a`) and, faint,
/// its first generation's front.
pub fn pareto_fronts(
    logs: &[Vec<GenerationLog>],
    (a, b): (usize, usize),
    names: (&str, &str),
    title: &str,
) -> Result<String, Error> {
    let mut svg = String::new();
    {
        let root = Svg::with_string(&mut svg, (800, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err("front"))?;
        let point = |p: &crate::search::FrontPoint| (p.objectives[a], p.objectives[b]);
        let shown = |l: &GenerationLog| -> Vec<(f64, f64)> {
            let mut v: Vec<(f64, f64)> = l
                .front
                .iter()
                .filter(|p| p.objectives.len() > a.max(b))
                .map(point)
                .filter(|p| p.0.is_finite() && p.1.is_finite() && p.0 > f64::MIN && p.1 > f64::MIN)
                .collect();
            v.sort_by(|x, y| x.0.total_cmp(&y.0));
            v
        };
        let all: Vec<(f64, f64)> =
            logs.iter().flat_map(|l| l.first().into_iter().chain(l.last()).flat_map(shown)).collect();
        let (x0, x1) = range(all.iter().map(|p| p.0));
        let (y0, y1) = range(all.iter().map(|p| p.1));
        let pad = |lo: f64, hi: f64| {
            let d = (hi - lo).max(1e-12) * 0.05;
            (lo - d)..(hi + d)
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(pad(x0, x1), pad(y0, y1))
            .map_err(draw_err("front"))?;
        chart.configure_mesh().x_desc(names.0).y_desc(names.1).draw().map_err(draw_err("front"))?;
        let palette = PALETTE;
        let mut hidden_objectives = false;
        for (r, log) in logs.iter().enumerate() {
            let c = palette[r % palette.len()];
            if let Some(first) = log.first() {
                let f = shown(first);
                chart
                    .draw_series(f.iter().map(|&p| Circle::new(p, 3, c.mix(0.35).filled())))
                    .map_err(draw_err("front"))?;
            }
            if let Some(last) = log.last() {
                let f = shown(last);
                chart.draw_series(LineSeries::new(f.clone(), c.stroke_width(1))).map_err(draw_err("front"))?;
                // A design below the front's best in an objective not drawn
                // (a third, such as `periodic`) is drawn hollow.
                let (full, below) = split_by_hidden(&last.front, (a, b));
                let hollow: Vec<(f64, f64)> = below.iter().map(|p| point(p)).collect();
                chart
                    .draw_series(hollow.iter().map(|&p| Circle::new(p, 4, c.stroke_width(2))))
                    .map_err(draw_err("front"))?;
                let full: Vec<(f64, f64)> = full.iter().map(|p| point(p)).collect();
                chart
                    .draw_series(full.iter().filter(|p| f.contains(p)).map(|&p| Circle::new(p, 4, c.filled())))
                    .map_err(draw_err("front"))?
                    .label(format!("replicate {r}: generation {}", last.generation))
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
                hidden_objectives |= !below.is_empty();
            }
        }
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .map_err(draw_err("front"))?
            .label("faint: generation 0")
            .legend(|(x, y)| Circle::new((x + 10, y), 3, BLACK.mix(0.35).filled()));
        if hidden_objectives {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(draw_err("front"))?
                .label("hollow: below the front's best in an objective not drawn")
                .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.stroke_width(2)));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight, "front")?;
        root.present().map_err(draw_err("front"))?;
    }
    Ok(svg)
}

/// The points of a front whose every objective other than `a` and `b` is
/// the front's best in it, and the others (none when there are only two).
fn split_by_hidden(
    front: &[crate::search::FrontPoint],
    (a, b): (usize, usize),
) -> (Vec<&crate::search::FrontPoint>, Vec<&crate::search::FrontPoint>) {
    let drawable = |p: &&crate::search::FrontPoint| {
        p.objectives.len() > a.max(b)
            && [p.objectives[a], p.objectives[b]].iter().all(|v| v.is_finite() && *v > f64::MIN)
    };
    let k = front.iter().map(|p| p.objectives.len()).max().unwrap_or(0);
    let best: Vec<f64> =
        (0..k).map(|j| front.iter().filter_map(|p| p.objectives.get(j).copied()).fold(f64::MIN, f64::max)).collect();
    front
        .iter()
        .filter(drawable)
        .partition(|p| (0..k).filter(|&j| j != a && j != b).all(|j| p.objectives.get(j).is_some_and(|&v| v >= best[j])))
}

/// A design drawn as its packing: disks at their relaxed positions with
/// their radii, coloured by material, the inputs and output marked, the walls
/// and the periodic box drawn.
pub fn packing(d: &DesignFile, title: &str) -> Result<String, Error> {
    let mut svg = String::new();
    {
        let (w, h) = (900u32, (900.0 * (d.ly + 0.1) / (d.lx + 0.1)) as u32 + 60);
        let root = Svg::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err("packing"))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(10)
            .build_cartesian_2d(-0.05..d.lx + 0.05, -0.05..d.ly + 0.05)
            .map_err(draw_err("packing"))?;
        let plot = chart.plotting_area();
        let px_per_unit = (w as f64 - 20.0) / (d.lx + 0.1);
        let (bit0, bit1) = if d.contrast == "mass" { ("light", "heavy") } else { ("soft", "stiff") };
        let values: &[f64] = if d.contrast == "mass" { &d.mass } else { &d.stiffness };
        let vmin = values.iter().cloned().fold(f64::INFINITY, f64::min);
        // The box: walls (thick) and the periodic sides (dashed).
        plot.draw(&PathElement::new(vec![(0.0, 0.0), (d.lx, 0.0)], BLACK.stroke_width(4)))
            .map_err(draw_err("packing"))?;
        plot.draw(&PathElement::new(vec![(0.0, d.ly), (d.lx, d.ly)], BLACK.stroke_width(4)))
            .map_err(draw_err("packing"))?;
        for x in [0.0, d.lx] {
            chart
                .draw_series(DashedLineSeries::new(vec![(x, 0.0), (x, d.ly)], 6, 6, BLACK.stroke_width(1)))
                .map_err(draw_err("packing"))?;
        }
        let plot = chart.plotting_area();
        let r = &d.evaluation.relaxed;
        #[allow(clippy::needless_range_loop)] // i indexes positions, radii, materials and ports alike
        for i in 0..r.x.len() {
            let light = values[i] == vmin;
            let fill = if light { RGBColor(250, 200, 90) } else { RGBColor(60, 80, 150) };
            let rad = (d.radius[i] * px_per_unit) as i32;
            // Periodic images of disks crossing the sides.
            for shift in [-d.lx, 0.0, d.lx] {
                let x = r.x[i] + shift;
                if x + d.radius[i] < -0.05 || x - d.radius[i] > d.lx + 0.05 {
                    continue;
                }
                let style = if shift == 0.0 { fill.filled() } else { fill.mix(0.35).filled() };
                plot.draw(&Circle::new((x, r.y[i]), rad, style)).map_err(draw_err("packing"))?;
                plot.draw(&Circle::new((x, r.y[i]), rad, BLACK.stroke_width(1))).map_err(draw_err("packing"))?;
            }
            let label = if d.inputs.contains(&i) {
                Some(("in", RED))
            } else if i == d.output || d.more_outputs.contains(&i) {
                Some(("out", RGBColor(0, 150, 0)))
            } else {
                None
            };
            if let Some((text, color)) = label {
                plot.draw(&Circle::new((r.x[i], r.y[i]), rad / 2, color.filled())).map_err(draw_err("packing"))?;
                plot.draw(&Text::new(
                    format!("{text} {i}"),
                    (r.x[i] - 0.02, r.y[i] + 0.012),
                    ("sans-serif", 16).into_font().color(&WHITE),
                ))
                .map_err(draw_err("packing"))?;
            }
        }
        let legend = format!(
            "{bit0} (bit 0, yellow)  {bit1} (bit 1, blue)   fitness {} = {:.4}",
            d.evaluation.fitness.name, d.evaluation.fitness.value
        );
        root.draw(&Text::new(legend, (20, h as i32 - 30), ("sans-serif", 18))).map_err(draw_err("packing"))?;
        root.present().map_err(draw_err("packing"))?;
    }
    Ok(svg)
}

/// The eigenfrequencies of a design in order, with the band gap shaded.
pub fn spectrum(d: &DesignFile, title: &str) -> Result<String, Error> {
    let mut svg = String::new();
    {
        let freqs = d.evaluation.eigenfrequencies.clone().unwrap_or_default();
        let root = Svg::with_string(&mut svg, (800, 500)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err("spectrum"))?;
        let (_, hi) = range(freqs.iter().copied());
        let n = freqs.len().max(1) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(-1.0..n, 0.0..hi)
            .map_err(draw_err("spectrum"))?;
        chart
            .configure_mesh()
            .x_desc("mode number")
            .y_desc("angular frequency")
            .draw()
            .map_err(draw_err("spectrum"))?;
        if let Some(g) = d.evaluation.band_gap {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(-1.0, g.low), (n, g.high)],
                    RGBColor(250, 200, 90).mix(0.4).filled(),
                )))
                .map_err(draw_err("spectrum"))?
                .label(format!("band gap {:.3} ({:.3} to {:.3})", g.width, g.low, g.high))
                .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], RGBColor(250, 200, 90).filled()));
        }
        chart
            .draw_series(freqs.iter().enumerate().map(|(k, &f)| Cross::new((k as f64, f), 4, RGBColor(31, 119, 180))))
            .map_err(draw_err("spectrum"))?;
        let drive = drive_omegas(d);
        for (k, &w) in drive.iter().enumerate() {
            let line = chart
                .draw_series(DashedLineSeries::new(vec![(-1.0, w), (n, w)], 6, 4, RED.stroke_width(1)))
                .map_err(draw_err("spectrum"))?;
            if k == 0 {
                line.label(drive_label(&drive)).legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
            }
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft, "spectrum")?;
        root.present().map_err(draw_err("spectrum"))?;
    }
    Ok(svg)
}

/// A gain for a legend: four decimals, or three digits where it is small.
fn gain_text(g: f64) -> String {
    if g.abs() >= 0.01 || g == 0.0 {
        format!("{g:.4}")
    } else {
        format!("{g:.3e}")
    }
}

/// The drive's frequencies (one, or each of its components).
fn drive_omegas(d: &DesignFile) -> Vec<f64> {
    d.evaluation.first_output_spectrum().iter().map(|a| a.omega).collect()
}

/// The legend of the drive frequencies' lines.
fn drive_label(drive: &[f64]) -> String {
    let list: Vec<String> = drive.iter().map(|w| format!("{w}")).collect();
    format!("drive omega = {}", list.join(", "))
}

/// Output `k`'s response (0: the first output; then `more_outputs` in
/// order) for each input case: its displacement in time (top) and its
/// magnitude spectrum with the drive frequency marked (bottom).
pub fn response(d: &DesignFile, title: &str, k: usize) -> Result<String, Error> {
    let disk = if k == 0 { Some(d.output) } else { d.more_outputs.get(k - 1).copied() };
    let signals: Option<std::collections::BTreeMap<&String, &Vec<f64>>> = match k {
        0 => Some(d.output_signal.iter().collect()),
        _ => d.more_output_signals.iter().map(|(c, v)| v.get(k - 1).map(|s| (c, s))).collect(),
    };
    let (Some(disk), Some(signals)) = (disk, signals.filter(|s| !s.is_empty())) else {
        return Err(Error::Invalid(format!("the design file holds no signal of its output {k} (counting from 0)")));
    };
    let y_desc = if d.more_outputs.is_empty() {
        "output x displacement".to_string()
    } else {
        format!("output (disk {disk}) x displacement")
    };
    let spectrum = d.evaluation.output_spectrum(k);
    let mut svg = String::new();
    {
        let root = Svg::with_string(&mut svg, (900, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err("response"))?;
        let root = root.titled(title, ("sans-serif", 22)).map_err(draw_err("response"))?;
        let (top, bottom) = root.split_vertically(380);
        let dt = d.evaluation.dt;
        let base = d.evaluation.relaxed.x.get(disk).copied().unwrap_or(0.0);
        let palette = PALETTE;
        let series: Vec<(&String, Vec<f64>)> =
            signals.iter().map(|(k, v)| (*k, v.iter().map(|x| x - base).collect::<Vec<f64>>())).collect();
        let steps = series.iter().map(|(_, v)| v.len()).max().unwrap_or(1);
        let (lo, hi) = range(series.iter().flat_map(|(_, v)| v.iter().copied()));
        let mut chart = ChartBuilder::on(&top)
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..steps as f64 * dt, lo..hi)
            .map_err(draw_err("response"))?;
        chart.configure_mesh().x_desc("time").y_desc(y_desc).draw().map_err(draw_err("response"))?;
        for (k, (label, v)) in series.iter().enumerate() {
            let c = palette[k % palette.len()];
            let stride = (v.len() / 2000).max(1);
            chart
                .draw_series(LineSeries::new(v.iter().enumerate().step_by(stride).map(|(n, x)| (n as f64 * dt, *x)), c))
                .map_err(draw_err("response"))?
                .label({
                    let at: Vec<String> = spectrum
                        .iter()
                        .map(|a| gain_text(Case::from_label(label).and_then(|c| a.gains.get(c)).unwrap_or(0.0)))
                        .collect();
                    let what = if at.len() > 1 { "gains" } else { "gain" };
                    format!("case {label}, {what} {}", at.join(", "))
                })
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight, "response")?;
        let spectra: Vec<(Vec<f64>, Vec<f64>)> = series
            .iter()
            .map(|(_, v)| {
                let half = &v[v.len() / 2..];
                let (w, m) = crate::evaluate::measure::spectrum(half, dt);
                let top = 4.0 * drive_omegas(d).into_iter().fold(0.0, f64::max);
                let keep: Vec<usize> = (1..w.len()).filter(|&k| w[k] < top).collect();
                (keep.iter().map(|&k| w[k]).collect(), keep.iter().map(|&k| m[k].max(1e-12)).collect())
            })
            .collect();
        let wmax = 4.0 * drive_omegas(d).into_iter().fold(0.0, f64::max);
        let (mlo, mhi) = (
            spectra.iter().flat_map(|(_, m)| m.iter().copied()).fold(f64::INFINITY, f64::min).max(1e-12),
            spectra.iter().flat_map(|(_, m)| m.iter().copied()).fold(0.0, f64::max).max(1e-11) * 2.0,
        );
        let mut chart = ChartBuilder::on(&bottom)
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..wmax, (mlo..mhi).log_scale())
            .map_err(draw_err("response"))?;
        chart
            .configure_mesh()
            .x_desc("angular frequency")
            .y_desc("|X(w)| (second half)")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(draw_err("response"))?;
        for (k, (w, m)) in spectra.iter().enumerate() {
            let c = palette[k % palette.len()];
            chart
                .draw_series(LineSeries::new(w.iter().copied().zip(m.iter().copied()), c))
                .map_err(draw_err("response"))?;
        }
        let drive = drive_omegas(d);
        for (k, &om) in drive.iter().enumerate() {
            let line = chart
                .draw_series(DashedLineSeries::new(vec![(om, mlo), (om, mhi)], 6, 4, RED.stroke_width(2)))
                .map_err(draw_err("response"))?;
            if k == 0 {
                line.label(drive_label(&drive)).legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
            }
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight, "response")?;
        root.present().map_err(draw_err("response"))?;
    }
    Ok(svg)
}
