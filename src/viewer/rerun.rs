//! The viewer with Rerun: streams, files, the entities logged and the
//! default layout (blueprint) sent with them.
//!
//! 2D views in Rerun draw y downwards; every packing and plot is logged in
//! its own coordinates (y up) under an entity whose transform flips y, so
//! that row 0 is at the bottom and hovering reads the true coordinates.

use super::draw::{self, Plot, Rgba, Sketch, BIAS, HEAVY, INK, INPUT, LIGHT, MORE_OUTPUTS, OUTPUT};
use super::layout::{self, Kind, Panel};
use super::*;
use rerun::blueprint as bp;
use rerun::{RecordingStream, RecordingStreamBuilder, TimeColumn};

fn rr_err(e: impl std::fmt::Display) -> Error {
    Error::Invalid(format!("rerun: {e}"))
}

/// A connection to the viewer (or a file).
pub struct Viewer {
    rec: RecordingStream,
}

/// Draw orders: the contact network over the disks, ports and labels above both.
const ORDER_DISKS: f32 = 10.0;
const ORDER_CONTACTS: f32 = 15.0;
const ORDER_ARROWS: f32 = 20.0;
const ORDER_PORTS: f32 = 30.0;
const ORDER_TEXT: f32 = 40.0;

/// Size of the plots drawn in 2D views (view units): as wide as the
/// panels they are drawn in.
const PLOT_W: f64 = 2.4;
const PLOT_H: f64 = 1.0;

fn material_colour(bit: u8) -> Rgba {
    if bit == 0 {
        LIGHT
    } else {
        HEAVY
    }
}

/// Each port's disk, mark radius, colour (inputs red and orange, the
/// output green) and label.
fn port_marks(v: &EvaluationView) -> Vec<(usize, f32, Rgba, String)> {
    v.ports()
        .into_iter()
        .enumerate()
        .map(|(k, i)| {
            let r = 0.4 * v.radius.get(i).copied().unwrap_or(0.05) as f32;
            if i == v.output || v.more_outputs.contains(&i) {
                (i, r, OUTPUT, format!("out {i}"))
            } else if v.bias.contains(&i) {
                (i, r, BIAS, format!("bias ({i})"))
            } else {
                (i, r, INPUT[k % 2], format!("in {} ({i})", (b'A' + k as u8) as char))
            }
        })
        .collect()
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Lines and marked or labelled points logged as one entity. A stream's
/// cost is counted in entities (each is a chunk to encode and index: about
/// a fifth of a millisecond apiece in `bench viewer`), so what is drawn
/// together and never picked apart (a box with its legend, a plot's axes
/// with their labels) is one layer.
#[derive(Default)]
struct Layer {
    strips: Vec<Vec<[f32; 2]>>,
    strip_colours: Vec<Rgba>,
    strip_radii: Vec<f32>,
    points: Vec<[f32; 2]>,
    point_colours: Vec<Rgba>,
    point_radii: Vec<f32>,
    labels: Vec<String>,
}

impl Layer {
    fn line(&mut self, strip: Vec<[f32; 2]>, colour: Rgba, radius: f32) {
        self.strips.push(strip);
        self.strip_colours.push(colour);
        self.strip_radii.push(radius);
    }

    /// A point drawn as a disk of `radius`, labelled unless `label` is empty.
    fn point(&mut self, at: [f32; 2], radius: f32, colour: Rgba, label: String) {
        self.points.push(at);
        self.point_radii.push(radius);
        self.point_colours.push(colour);
        self.labels.push(label);
    }

    /// The ports' marks and labels at the disks' positions `pos`.
    fn ports(&mut self, v: &EvaluationView, pos: &[[f32; 2]]) {
        for (i, r, colour, label) in port_marks(v) {
            if let Some(&at) = pos.get(i) {
                self.point(at, r, colour, label);
            }
        }
    }

    /// Text anchored at `at`.
    fn text(&mut self, at: [f32; 2], label: String, colour: Rgba) {
        self.point(at, 0.0005, colour, label);
    }

    /// A plot's axes: lines, ticks and their labels.
    fn axes(plot: &Plot) -> Layer {
        let Sketch { strips, labels } = plot.axes();
        let mut l = Layer::default();
        for strip in strips {
            l.line(strip, INK, 0.002);
        }
        for (at, label) in labels {
            l.text(at, label, draw::TEXT);
        }
        l
    }

    /// The walls (top and bottom) and the periodic box's sides of an
    /// `lx` by `ly` packing.
    fn walls(&mut self, lx: f64, ly: f64) {
        let (lx, ly) = (lx as f32, ly as f32);
        self.line(vec![[0.0, 0.0], [lx, 0.0]], INK, 0.003);
        self.line(vec![[0.0, ly], [lx, ly]], INK, 0.003);
        self.line(vec![[0.0, 0.0], [0.0, ly]], [120, 120, 120, 255], 0.001);
        self.line(vec![[lx, 0.0], [lx, ly]], [120, 120, 120, 255], 0.001);
    }

    /// A packing's box with the legend of its two materials, as the
    /// packing views and an evolution's best design draw it.
    fn packing_frame(v: &EvaluationView) -> Layer {
        let mut l = Layer::default();
        l.walls(v.lx, v.ly);
        l.legend(v, true, false);
        l
    }

    /// The legend of a packing: the two materials to the right of the
    /// box, the contacts beneath it.
    fn legend(&mut self, v: &EvaluationView, materials: bool, contacts: bool) {
        let r = v.radius.first().copied().unwrap_or(0.05) as f32;
        let x = v.lx as f32 + 2.0 * r;
        let row = |k: usize| v.ly as f32 - r - 2.4 * r * k as f32;
        if materials {
            let what = if v.contrast == "stiffness" { "k" } else { "m" };
            let values = v.material_values();
            for (b, colour) in [LIGHT, HEAVY].into_iter().enumerate() {
                let name = match values[b] {
                    Some(x) => format!("bit {b}: {what} = {x}"),
                    None => format!("bit {b}: none"),
                };
                self.point([x, row(b)], 0.6 * r, colour, String::new());
                self.text([x, row(b) - 0.9 * r], name, draw::TEXT);
            }
        }
        if contacts {
            let (lo, hi) = v.contact_stiffness_range();
            let at = |j: usize| [(0.2 + 0.5 * j as f32) * v.lx as f32, -1.8 * r];
            let ks = if hi > lo { vec![lo, hi] } else { vec![lo] };
            for (j, k) in ks.into_iter().enumerate() {
                let [cx, cy] = at(j);
                self.line(vec![[cx - 0.6 * r, cy], [cx + 0.6 * r, cy]], draw::stiffness_colour(k, lo, hi), 0.15 * r);
                let width = if j == 0 { " (width: overlap)" } else { "" };
                self.text([cx, cy - 0.6 * r], format!("contact k = {k:.3}{width}"), draw::TEXT);
            }
        }
    }
}

impl Viewer {
    /// Open a recording stream to `target`.
    pub fn open(target: &Target, name: &str) -> Result<Viewer, Error> {
        let b = RecordingStreamBuilder::new("grainlogic").recording_name(name);
        let rec = match target {
            Target::Save(p) => b.save(p).map_err(rr_err)?,
            Target::Spawn => b.spawn().map_err(rr_err)?,
            Target::Connect(None) => b.connect_grpc().map_err(rr_err)?,
            Target::Connect(Some(url)) => b.connect_grpc_opts(url.clone()).map_err(rr_err)?,
        };
        Ok(Viewer { rec })
    }

    /// Send `panel` as the layout, the panels around it collapsed, the
    /// time cursor on `timeline` following the data as it comes.
    fn send_layout(&self, panel: &Panel, timeline: &str) -> Result<(), Error> {
        let root: bp::ContainerLike = container(panel);
        let root = match root {
            bp::ContainerLike::View(_) => bp::ContainerLike::Tabs(bp::Tabs::new([root])),
            other => other,
        };
        use bp::components::PanelState;
        bp::Blueprint::new(root)
            .with_auto_views(false)
            .with_blueprint_panel(bp::BlueprintPanel::from_state(PanelState::Collapsed))
            .with_selection_panel(bp::SelectionPanel::from_state(PanelState::Collapsed))
            .with_time_panel(
                bp::TimePanel::new()
                    .with_state(PanelState::Collapsed)
                    .with_timeline(timeline)
                    .with_play_state(bp::components::PlayState::Following),
            )
            .send(&self.rec, bp::BlueprintActivation::default())
            .map_err(rr_err)
    }

    /// Send the layout of an evolution of `replicates` replicates.
    pub fn send_evolution_layout(&self, replicates: usize) -> Result<(), Error> {
        self.send_layout(&layout::evolution(replicates), "generation")
    }

    fn static_(&self, path: impl Into<rerun::EntityPath>, a: &impl rerun::AsComponents) -> Result<(), Error> {
        self.rec.log_static(path, a).map_err(rr_err)
    }

    /// A 2D leaf entity's data (one or more archetypes), with its y
    /// flipped (see the module's note); static, or at the current time if
    /// `timed`. One call for all: each call costs a chunk to encode.
    fn draw2d(
        &self,
        path: impl Into<rerun::EntityPath>,
        parts: &[&dyn rerun::AsComponents],
        timed: bool,
    ) -> Result<(), Error> {
        let flip = rerun::Transform3D::from_scale((1.0, -1.0, 1.0));
        let mut all: Vec<&dyn rerun::AsComponents> = vec![&flip];
        all.extend_from_slice(parts);
        if timed {
            self.rec.log(path, &all).map_err(rr_err)
        } else {
            self.rec.log_static(path, &all).map_err(rr_err)
        }
    }

    /// A 2D leaf entity's data, static, with its y flipped.
    fn put2d(&self, path: impl Into<rerun::EntityPath>, a: &impl rerun::AsComponents) -> Result<(), Error> {
        self.draw2d(path, &[a], false)
    }

    /// A 2D leaf entity's data at the current time, with its y flipped.
    fn log2d(&self, path: impl Into<rerun::EntityPath>, a: &impl rerun::AsComponents) -> Result<(), Error> {
        self.draw2d(path, &[a], true)
    }

    /// Log `layer` at `path`: its lines at the contacts' draw order (above
    /// the disks), its points and text above everything; static, or at the
    /// current time if `timed`.
    fn layer(&self, path: impl Into<rerun::EntityPath>, layer: &Layer, timed: bool) -> Result<(), Error> {
        let lines = rerun::LineStrips2D::new(layer.strips.iter().cloned())
            .with_colors(layer.strip_colours.clone())
            .with_radii(layer.strip_radii.clone())
            .with_draw_order(ORDER_CONTACTS);
        let points = rerun::Points2D::new(layer.points.iter().copied())
            .with_colors(layer.point_colours.clone())
            .with_radii(layer.point_radii.clone())
            .with_labels(layer.labels.clone())
            .with_show_labels(true)
            .with_draw_order(ORDER_TEXT);
        let mut parts: Vec<&dyn rerun::AsComponents> = Vec::new();
        if !layer.strips.is_empty() {
            parts.push(&lines);
        }
        if !layer.points.is_empty() {
            parts.push(&points);
        }
        self.draw2d(path, &parts, timed)
    }

    /// Ports' marks and labels (inputs red and orange, the output green),
    /// once; their positions come with the disks' frames.
    fn port_marks(&self, path: String, v: &EvaluationView) -> Result<(), Error> {
        let marks = port_marks(v);
        self.put2d(
            path,
            &rerun::Points2D::update_fields()
                .with_radii(marks.iter().map(|m| m.1).collect::<Vec<_>>())
                .with_colors(marks.iter().map(|m| m.2).collect::<Vec<_>>())
                .with_labels(marks.into_iter().map(|m| m.3))
                .with_show_labels(true)
                .with_draw_order(ORDER_PORTS),
        )
    }

    /// Log an evaluation: per case on the `time` timeline (simulated
    /// time) the packing, contacts, ports, drive and output; the output
    /// spectrum with the drive frequency; the response at the drive; the
    /// modes and band gap; the truth table.
    pub fn log_evaluation(&self, v: &EvaluationView) -> Result<(), Error> {
        self.log_packing(v)?;
        for (label, c) in &v.cases {
            for b in c.blocks() {
                self.log_block(v, label, &b)?;
            }
        }
        self.log_results(v)
    }

    /// Send the layout and log what is drawn before the packing moves: per
    /// case the box, walls and legend, the disks' radii and colours, the
    /// ports' marks and the signals' names; the parts of the response view
    /// that the run does not change (box, contact network, ports, legend
    /// and colour scale). Uses the view's packing fields and case labels
    /// only. The stream is flushed without waiting, so that these are
    /// written while the packing is simulated.
    pub fn log_packing(&self, v: &EvaluationView) -> Result<(), Error> {
        self.send_layout(&layout::evaluation(&v.labels, v.with_modes), "time")?;
        let colours: Vec<Rgba> = v.bits.iter().map(|&b| material_colour(b)).collect();
        let radii = f32s(&v.radius);
        let frame = Layer::packing_frame(v);
        for label in &v.labels {
            let base = layout::case_entity(label);
            let packing = format!("{base}/packing");
            self.layer(format!("{packing}/frame"), &frame, false)?;
            // Disks: radii and colours once; positions come in blocks of frames.
            self.put2d(
                format!("{packing}/disks"),
                &rerun::Points2D::update_fields()
                    .with_radii(radii.clone())
                    .with_colors(colours.clone())
                    .with_draw_order(ORDER_DISKS),
            )?;
            self.port_marks(format!("{packing}/ports"), v)?;
            let names: Vec<String> = v
                .inputs
                .iter()
                .enumerate()
                .map(|(k, i)| format!("input {} ({i})", (b'A' + k as u8) as char))
                .chain(v.bias.iter().map(|i| format!("bias ({i})")))
                .chain([format!("output ({})", v.output)])
                .chain(v.more_outputs.iter().map(|o| format!("output ({o})")))
                .collect();
            let series_colours: Vec<Rgba> = (0..v.inputs.len())
                .map(|k| INPUT[k % 2])
                .chain(v.bias.iter().map(|_| BIAS))
                .chain([OUTPUT])
                .chain(v.more_outputs.iter().enumerate().map(|(k, _)| MORE_OUTPUTS[k % MORE_OUTPUTS.len()]))
                .collect();
            self.static_(
                format!("{base}/signals"),
                &rerun::SeriesLines::new().with_names(names).with_colors(series_colours),
            )?;
            self.response_frame(&format!("{base}/response"), v)?;
        }
        self.rec.flush_async().map_err(rr_err)
    }

    /// Log a block of drawn frames of case `label`: the disks' and ports'
    /// positions, the contact network and the drive and output time
    /// series, column by column.
    pub fn log_block(&self, v: &EvaluationView, label: &str, b: &Block) -> Result<(), Error> {
        let f = &b.frames;
        let time = || TimeColumn::new_duration_secs("time", f.times.iter().copied());
        let step = || TimeColumn::new_sequence("step", f.steps.iter().map(|&s| s as i64));
        let base = layout::case_entity(label);
        let n = f.particles.max(1);
        let drawn: Vec<[f32; 2]> = f.positions.iter().enumerate().map(|(k, &p)| v.drawn(k % n, p)).collect();
        let cols = rerun::Points2D::update_fields()
            .with_positions(drawn.iter().copied())
            .columns(std::iter::repeat_n(n, f.len()))
            .map_err(rr_err)?;
        self.rec.send_columns(format!("{base}/packing/disks"), [time(), step()], cols).map_err(rr_err)?;
        let ports = v.ports();
        let ppos: Vec<[f32; 2]> = drawn.chunks(n).flat_map(|frame| ports.iter().map(|&i| frame[i])).collect();
        let cols = rerun::Points2D::update_fields()
            .with_positions(ppos)
            .columns(std::iter::repeat_n(ports.len(), f.len()))
            .map_err(rr_err)?;
        self.rec.send_columns(format!("{base}/packing/ports"), [time(), step()], cols).map_err(rr_err)?;
        // The inputs' drives and the outputs, as the series of one plot.
        let k = b.drive.len() + 1 + b.more_outputs.len();
        let values: Vec<f64> = (0..f.len())
            .flat_map(|j| {
                b.drive.iter().map(move |d| d[j]).chain([b.output[j]]).chain(b.more_outputs.iter().map(move |d| d[j]))
            })
            .collect();
        let cols = rerun::Scalars::new(values).columns(std::iter::repeat_n(k, f.len())).map_err(rr_err)?;
        self.rec.send_columns(format!("{base}/signals"), [time(), step()], cols).map_err(rr_err)
    }

    /// Log what is known once the run is over: per case the output
    /// spectrum with the drive frequency and the response at the drive;
    /// the modes and band gap; the truth table.
    pub fn log_results(&self, v: &EvaluationView) -> Result<(), Error> {
        for (label, c) in &v.cases {
            let base = layout::case_entity(label);
            self.spectrum(&format!("{base}/spectrum"), v, c)?;
            self.response(&format!("{base}/response"), v, c)?;
        }
        if v.with_modes {
            self.modes(v)?;
        }
        let rows: Vec<draw::TruthRow> = v
            .cases
            .iter()
            .map(|(l, c)| draw::TruthRow { label: l.clone(), gains: c.gains_or_gain(), steady: c.steady.clone() })
            .collect();
        let drive = v.drive_frequencies();
        let text = draw::truth_table(&v.scene, &v.genome, &rows, (&v.fitness.0, v.fitness.1), v.band_gap, &drive);
        self.static_("evaluation", &rerun::TextDocument::from_markdown(text))
    }

    /// The output's spectrum as a plot with a log scale, and the drive
    /// frequency as a marked line in it.
    fn spectrum(&self, path: &str, v: &EvaluationView, c: &super::CaseView) -> Result<(), Error> {
        let drive = v.drive_frequencies();
        // The output's, then each further output's (coloured as in the
        // signals plot), on one scale.
        let all: Vec<&(Vec<f64>, Vec<f64>)> = std::iter::once(&c.spectrum).chain(&c.more_spectra).collect();
        let magnitudes = || all.iter().flat_map(|(_, m)| m.iter().copied()).filter(|x| x.is_finite());
        let peak = magnitudes().fold(0.0, f64::max);
        let floor = magnitudes().filter(|&x| x > peak * 1e-8).fold(peak, f64::min);
        let top = drive.iter().copied().fold(0.0, f64::max);
        let several = all.len() > 1;
        let plot = Plot {
            x: draw::Axis::linear("ω (angular frequency)", 0.0, 4.0 * top),
            y: draw::Axis::log(if several { "|X(ω)| of the outputs" } else { "|X(ω)| of the output" }, floor, peak),
            width: PLOT_W,
            height: 0.7 * PLOT_H,
        };
        let mut axes = Layer::axes(&plot);
        for &omega in &drive {
            let (a, b) = (plot.at(omega, plot.y.lo), plot.at(omega, plot.y.hi));
            axes.line(vec![a, b], draw::DRIVE, 0.004);
            axes.text([b[0] + 0.1 * PLOT_W as f32, 0.8 * b[1]], format!("drive ω = {omega:.4}"), draw::DRIVE);
        }
        let outputs = std::iter::once(v.output).chain(v.more_outputs.iter().copied());
        let colours = std::iter::once(OUTPUT).chain((0..).map(|k| MORE_OUTPUTS[k % MORE_OUTPUTS.len()]));
        for (k, ((o, colour), (w, m))) in outputs.zip(colours).zip(all).enumerate() {
            let line: Vec<[f32; 2]> = w.iter().zip(m).map(|(&w, &m)| plot.at(w, m.max(plot.y.lo))).collect();
            if several {
                // A legend at the top right, in the lines' colours.
                let h = plot.height as f32;
                axes.text([0.8 * plot.width as f32, (0.95 - 0.12 * k as f32) * h], format!("output ({o})"), colour);
            }
            let entity = if k == 0 { format!("{path}/output") } else { format!("{path}/output_{o}") };
            self.put2d(entity, &rerun::LineStrips2D::new([line]).with_colors([colour]).with_radii([0.004]))?;
        }
        self.layer(format!("{path}/axes"), &axes, false)
    }

    /// The parts of the response view that do not depend on the run: the
    /// box, the contact network of the relaxed packing (a strip per
    /// contact, as wide as the overlap, coloured by the contact's
    /// stiffness), the ports, the legend and the colour scale.
    fn response_frame(&self, path: &str, v: &EvaluationView) -> Result<(), Error> {
        let rest = v.rest();
        let mut frame = Layer::default();
        frame.walls(v.lx, v.ly);
        let (lo, hi) = v.contact_stiffness_range();
        for c in v.contacts().of(&rest) {
            for seg in draw::contact_segments(&c, rest[c.i], rest[c.j]) {
                frame.line(seg.to_vec(), draw::stiffness_colour(c.k, lo, hi), 0.5 * c.overlap as f32);
            }
        }
        frame.ports(v, &rest);
        frame.legend(v, false, true);
        // The colour scale to the right of the box, 1e-3 at the bottom.
        let rad = v.radius.first().copied().unwrap_or(0.05) as f32;
        let steps = 7;
        let x = v.lx as f32 + 2.0 * rad;
        let ratio = |k: usize| 10f64.powf(-draw::RESPONSE_DECADES * (1.0 - k as f64 / (steps - 1) as f64));
        for k in 0..steps {
            let at = [x, k as f32 * (v.ly as f32 - rad) / (steps - 1) as f32 + 0.5 * rad];
            frame.point(at, 0.35 * rad, draw::response_colour(ratio(k)), String::new());
            if k % 2 == 0 {
                frame.text([at[0] + 2.2 * rad, at[1]], format!("{:.0e}", ratio(k)), draw::TEXT);
            }
        }
        frame.text([x + rad, v.ly as f32 + 1.2 * rad], "|u|/A at ω; arrows: phase".into(), draw::TEXT);
        self.layer(format!("{path}/frame"), &frame, false)
    }

    /// Each disk's response at the drive frequency: colour for the
    /// amplitude relative to the drive (log scale), an arrow for the phase.
    fn response(&self, path: &str, v: &EvaluationView, c: &CaseView) -> Result<(), Error> {
        let r = &c.response;
        if r.amplitude.len() != v.x0.len() {
            return Ok(());
        }
        let a0 = if v.drive_amplitude > 0.0 { v.drive_amplitude } else { 1.0 };
        let rest = v.rest();
        let colours: Vec<Rgba> = r.amplitude.iter().map(|&a| draw::response_colour(a / a0)).collect();
        let disks = rerun::Points2D::new(rest.clone())
            .with_radii(f32s(&v.radius))
            .with_colors(colours)
            .with_draw_order(ORDER_DISKS);
        let arrows: Vec<[f32; 2]> = r
            .phase
            .iter()
            .zip(&v.radius)
            .map(|(&p, &rad)| [(0.8 * rad * p.cos()) as f32, (0.8 * rad * p.sin()) as f32])
            .collect();
        let phase = rerun::Arrows2D::from_vectors(arrows)
            .with_origins(rest)
            .with_colors([[255, 255, 255, 255]])
            .with_radii([0.003])
            .with_draw_order(ORDER_ARROWS);
        self.draw2d(format!("{path}/disks"), &[&disks, &phase], false)
    }

    /// The eigenfrequencies against the mode index with the band gap and
    /// the drive frequency marked; the shapes of the modes nearest the
    /// drive and at the gap's edges as arrows.
    fn modes(&self, v: &EvaluationView) -> Result<(), Error> {
        let f = v.eigenfrequencies.clone().unwrap_or_default();
        let drive = v.drive_frequencies();
        let top = f.iter().copied().fold(drive.iter().copied().fold(v.omega, f64::max), f64::max);
        let plot = Plot {
            x: draw::Axis::linear("mode index", 0.0, f.len().max(1) as f64 + 1.0),
            y: draw::Axis::linear("eigenfrequency ω", 0.0, 1.05 * top),
            width: PLOT_W,
            height: PLOT_H,
        };
        let path = "modes/frequencies";
        self.layer(format!("{path}/axes"), &Layer::axes(&plot), false)?;
        let pts: Vec<[f32; 2]> = f.iter().enumerate().map(|(k, &w)| plot.at(k as f64 + 1.0, w)).collect();
        self.put2d(
            format!("{path}/modes"),
            &rerun::Points2D::new(pts).with_radii([0.008]).with_colors([[120, 170, 255, 255]]),
        )?;
        let gap = match v.band_gap {
            Some((w, lo, hi)) => {
                let (a, b) = (plot.at(plot.x.lo, lo), plot.at(plot.x.hi, hi));
                vec![(
                    vec![[a[0], a[1]], [b[0], a[1]], [b[0], b[1]], [a[0], b[1]], [a[0], a[1]]],
                    format!("band gap {w:.4}"),
                )]
            }
            None => Vec::new(),
        };
        self.put2d(
            format!("{path}/band_gap"),
            &rerun::LineStrips2D::new(gap.iter().map(|g| g.0.clone()))
                .with_labels(gap.iter().map(|g| g.1.clone()))
                .with_colors([[240, 190, 60, 255]])
                .with_radii([0.003])
                .with_show_labels(true),
        )?;
        let lines: Vec<[[f32; 2]; 2]> = drive.iter().map(|&w| [plot.at(plot.x.lo, w), plot.at(plot.x.hi, w)]).collect();
        self.put2d(
            format!("{path}/drive_frequency"),
            &rerun::LineStrips2D::new(lines)
                .with_colors([draw::DRIVE])
                .with_radii([0.003])
                .with_labels(drive.iter().map(|w| format!("drive ω = {w:.4}")))
                .with_show_labels(true),
        )?;
        let n = v.x0.len();
        let rest = v.rest();
        for (role, k) in draw::picked_modes(&f, v.band_gap, v.omega) {
            let base = format!("modes/shape/{role}");
            let disks = rerun::Points2D::new(rest.clone())
                .with_radii(f32s(&v.radius))
                .with_colors(
                    v.bits
                        .iter()
                        .map(|&b| {
                            let [r, g, bl, _] = material_colour(b);
                            [r, g, bl, 110]
                        })
                        .collect::<Vec<_>>(),
                )
                .with_draw_order(ORDER_DISKS);
            // Displacements u = M^-1/2 v, scaled so that the largest is 0.8 radius.
            let vectors: Vec<[f64; 2]> = match &v.mode_shapes {
                Some(s) if s.len() >= (k + 1) * 2 * n => (0..n)
                    .map(|i| {
                        let w = 1.0 / v.mass.get(i).copied().unwrap_or(1.0).sqrt();
                        [w * s[k * 2 * n + 2 * i], w * s[k * 2 * n + 2 * i + 1]]
                    })
                    .collect(),
                _ => vec![[0.0; 2]; n],
            };
            let big = vectors.iter().map(|u| u[0].hypot(u[1])).fold(0.0, f64::max);
            let scale = if big > 0.0 { 0.8 * v.radius.first().copied().unwrap_or(0.05) / big } else { 0.0 };
            let arrows =
                rerun::Arrows2D::from_vectors(vectors.iter().map(|u| [(scale * u[0]) as f32, (scale * u[1]) as f32]))
                    .with_origins(rest.clone())
                    .with_colors([[255, 255, 255, 255]])
                    .with_radii([0.004])
                    .with_draw_order(ORDER_ARROWS);
            self.draw2d(format!("{base}/disks"), &[&disks, &arrows], false)?;
            let r = v.radius.first().copied().unwrap_or(0.05) as f32;
            let mut title = Layer::default();
            title.text(
                [0.5 * v.lx as f32, v.ly as f32 + 1.6 * r],
                format!("mode {} · ω = {:.4}", k + 1, f[k]),
                draw::TEXT,
            );
            self.layer(format!("{base}/title"), &title, false)?;
        }
        Ok(())
    }

    /// Log one generation of an evolution on the `generation` timeline:
    /// best and mean fitness, the population's ages and fitnesses (the
    /// non-dominated ones marked), and the best design with its gains.
    pub fn log_generation(
        &self,
        replicate: usize,
        log: &crate::search::GenerationLog,
        best: Option<&EvaluationView>,
    ) -> Result<(), Error> {
        self.rec.set_time_sequence("generation", log.generation as i64);
        let base = layout::replicate_entity(replicate);
        if log.generation == 0 {
            self.static_(format!("{base}/fitness/best"), &rerun::SeriesLines::new().with_names(["best"]))?;
            self.static_(
                format!("{base}/fitness/mean"),
                &rerun::SeriesLines::new().with_names(["mean"]).with_colors([[150, 150, 150, 255]]),
            )?;
        }
        self.rec.log(format!("{base}/fitness/best"), &rerun::Scalars::new([log.best_fitness])).map_err(rr_err)?;
        self.rec.log(format!("{base}/fitness/mean"), &rerun::Scalars::new([log.mean_fitness])).map_err(rr_err)?;
        // The population: age against fitness, the front of those no other
        // member beats in both (younger or as young, and fitter or as fit).
        let finite: Vec<(f64, f64)> = log
            .ages
            .iter()
            .zip(&log.fitnesses)
            .filter(|(_, f)| f.is_finite())
            .map(|(&a, &f)| (f64::from(a), f))
            .collect();
        let top = finite.iter().map(|p| p.1).fold(0.0, f64::max);
        let oldest = finite.iter().map(|p| p.0).fold(1.0, f64::max);
        let plot = Plot {
            x: draw::Axis::linear("age (generations)", 0.0, oldest),
            y: draw::Axis::linear("fitness", 0.0, if top > 0.0 { 1.05 * top } else { 1.0 }),
            width: PLOT_W,
            height: PLOT_H,
        };
        let path = format!("{base}/age_fitness");
        self.layer(format!("{path}/axes"), &Layer::axes(&plot), true)?;
        let dominated = |p: &(f64, f64)| finite.iter().any(|q| q.0 <= p.0 && q.1 >= p.1 && (q.0 < p.0 || q.1 > p.1));
        let (front, rest): (Vec<_>, Vec<_>) = finite.iter().partition(|p| !dominated(p));
        let pts = |s: &[(f64, f64)]| s.iter().map(|p| plot.at(p.0, p.1)).collect::<Vec<_>>();
        self.log2d(
            format!("{path}/population"),
            &rerun::Points2D::new(pts(&rest)).with_radii([0.012]).with_colors([[150, 150, 150, 255]]),
        )?;
        self.log2d(
            format!("{path}/front"),
            &rerun::Points2D::new(pts(&front)).with_radii([0.016]).with_colors([[240, 190, 60, 255]]),
        )?;
        if let Some(v) = best {
            let path = format!("{base}/best_design");
            if log.generation == 0 {
                self.layer(format!("{path}/frame"), &Layer::packing_frame(v), false)?;
            }
            let colours: Vec<Rgba> = v.bits.iter().map(|&b| material_colour(b)).collect();
            let pos = v.rest();
            self.log2d(
                format!("{path}/disks"),
                &rerun::Points2D::new(pos.clone())
                    .with_radii(f32s(&v.radius))
                    .with_colors(colours)
                    .with_draw_order(ORDER_DISKS),
            )?;
            let mut ports = Layer::default();
            ports.ports(v, &pos);
            self.layer(format!("{path}/ports"), &ports, true)?;
            for (label, c) in &v.cases {
                if log.generation == 0 {
                    let colour = match label.as_str() {
                        "11" => OUTPUT,
                        "10" => INPUT[0],
                        _ => INPUT[1],
                    };
                    self.static_(
                        format!("{base}/best_gains/G{label}"),
                        &rerun::SeriesLines::new().with_names([format!("G{label}")]).with_colors([colour]),
                    )?;
                }
                self.rec.log(format!("{base}/best_gains/G{label}"), &rerun::Scalars::new([c.gain])).map_err(rr_err)?;
            }
        }
        Ok(())
    }

    /// Flush and close.
    pub fn close(self) -> Result<(), Error> {
        self.rec.flush_blocking().map_err(rr_err)
    }
}

/// The blueprint container or view of a layout panel.
fn container(p: &Panel) -> bp::ContainerLike {
    match p {
        Panel::View { kind, name, origin } => {
            let (name, origin, q) = (name.clone(), origin.as_str(), ["+ $origin/**"]);
            match kind {
                Kind::Spatial2D => bp::Spatial2DView::new(name).with_origin(origin).with_contents(q).into(),
                Kind::TimeSeries => bp::TimeSeriesView::new(name).with_origin(origin).with_contents(q).into(),
                Kind::Text => bp::TextDocumentView::new(name).with_origin(origin).with_contents(q).into(),
            }
        }
        Panel::Row(ps, shares) => {
            bp::Horizontal::new(ps.iter().map(container)).with_column_shares(shares.clone()).into()
        }
        Panel::Column(ps, shares, name) => {
            let c = bp::Vertical::new(ps.iter().map(container)).with_row_shares(shares.clone());
            match name {
                Some(n) => c.with_name(n.clone()).into(),
                None => c.into(),
            }
        }
        Panel::Tabs(ps) => bp::Tabs::new(ps.iter().map(container)).into(),
    }
}
