//! The viewer with Rerun: streams, files, the entities logged and the
//! default layout (blueprint) sent with them.
//!
//! 2D views in Rerun draw y downwards; every packing and plot is logged in
//! its own coordinates (y up) under an entity whose transform flips y, so
//! that row 0 is at the bottom and hovering reads the true coordinates.

use super::draw::{self, Plot, Rgba, Sketch, HEAVY, INK, INPUT, LIGHT, OUTPUT};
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

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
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

    /// A 2D leaf entity's data, static, with its y flipped (see the module's note).
    fn put2d(&self, path: impl Into<rerun::EntityPath>, a: &impl rerun::AsComponents) -> Result<(), Error> {
        // One call for both: each call costs a chunk to encode.
        let flip = rerun::Transform3D::from_scale((1.0, -1.0, 1.0));
        self.rec.log_static(path, &[a as &dyn rerun::AsComponents, &flip]).map_err(rr_err)
    }

    /// A 2D leaf entity's data at the current time, with its y flipped.
    fn log2d(&self, path: impl Into<rerun::EntityPath>, a: &impl rerun::AsComponents) -> Result<(), Error> {
        let path = path.into();
        self.rec.log(path.clone(), a).map_err(rr_err)?;
        self.y_up(path)
    }

    /// Flip y of the 2D leaf entity `path` (see the module's note).
    fn y_up(&self, path: impl Into<rerun::EntityPath>) -> Result<(), Error> {
        self.static_(path, &rerun::Transform3D::from_scale((1.0, -1.0, 1.0)))
    }

    fn box_lines(&self, prefix: &str, lx: f64, ly: f64) -> Result<(), Error> {
        let (lx, ly) = (lx as f32, ly as f32);
        let walls = [[[0.0, 0.0], [lx, 0.0]], [[0.0, ly], [lx, ly]]];
        self.put2d(
            format!("{prefix}/walls"),
            &rerun::LineStrips2D::new(walls).with_colors([INK]).with_radii([0.003]).with_draw_order(ORDER_CONTACTS),
        )?;
        let sides = [[[0.0, 0.0], [0.0, ly]], [[lx, 0.0], [lx, ly]]];
        self.put2d(
            format!("{prefix}/periodic_box"),
            &rerun::LineStrips2D::new(sides).with_colors([[120, 120, 120, 255]]).with_radii([0.001]),
        )
    }

    /// Text at points, drawn above everything else.
    fn labels(&self, path: String, at: &[([f32; 2], String)], colour: Rgba, timed: bool) -> Result<(), Error> {
        let p = rerun::Points2D::new(at.iter().map(|a| a.0))
            .with_labels(at.iter().map(|a| a.1.clone()))
            .with_colors([colour])
            .with_radii([0.0005])
            .with_show_labels(true)
            .with_draw_order(ORDER_TEXT);
        if timed {
            self.log2d(path, &p)
        } else {
            self.put2d(path, &p)
        }
    }

    /// A plot's axes (lines, ticks and their labels) at `path`.
    fn axes(&self, path: &str, plot: &Plot, timed: bool) -> Result<(), Error> {
        let Sketch { strips, labels } = plot.axes();
        let lines = rerun::LineStrips2D::new(strips).with_colors([INK]).with_radii([0.002]);
        if timed {
            self.log2d(format!("{path}/lines"), &lines)?;
        } else {
            self.put2d(format!("{path}/lines"), &lines)?;
        }
        self.labels(format!("{path}/labels"), &labels, draw::TEXT, timed)
    }

    /// A legend of a packing at `path`: the two materials to the right of
    /// the box, the contacts beneath it.
    fn legend(&self, path: &str, v: &EvaluationView, materials: bool, contacts: bool) -> Result<(), Error> {
        let r = v.radius.first().copied().unwrap_or(0.05) as f32;
        let x = v.lx as f32 + 2.0 * r;
        let row = |k: usize| v.ly as f32 - r - 2.4 * r * k as f32;
        let mut text = Vec::new();
        if materials {
            let what = if v.contrast == "stiffness" { "k" } else { "m" };
            let values = v.material_values();
            let name = |b: usize| match values[b] {
                Some(x) => format!("bit {b}: {what} = {x}"),
                None => format!("bit {b}: none"),
            };
            self.put2d(
                format!("{path}/legend/materials"),
                &rerun::Points2D::new([[x, row(0)], [x, row(1)]])
                    .with_radii([0.6 * r])
                    .with_colors([LIGHT, HEAVY])
                    .with_draw_order(ORDER_DISKS),
            )?;
            text = vec![([x, row(0) - 0.9 * r], name(0)), ([x, row(1) - 0.9 * r], name(1))];
        }
        if contacts {
            let (lo, hi) = v.contact_stiffness_range();
            let at = |j: usize| [(0.2 + 0.5 * j as f32) * v.lx as f32, -1.8 * r];
            let strip = |j: usize| [[at(j)[0] - 0.6 * r, at(j)[1]], [at(j)[0] + 0.6 * r, at(j)[1]]];
            let mut strips = vec![strip(0)];
            let mut labels = vec![format!("contact k = {lo:.3}")];
            let mut colours = vec![draw::stiffness_colour(lo, lo, hi)];
            if hi > lo {
                strips.push(strip(1));
                labels.push(format!("contact k = {hi:.3}"));
                colours.push(draw::stiffness_colour(hi, lo, hi));
            }
            labels[0].push_str(" (width: overlap)");
            text.extend(labels.into_iter().enumerate().map(|(j, l)| ([at(j)[0], at(j)[1] - 0.6 * r], l)));
            self.put2d(
                format!("{path}/legend/contacts"),
                &rerun::LineStrips2D::new(strips).with_radii([0.15 * r]).with_colors(colours),
            )?;
        }
        self.labels(format!("{path}/legend/text"), &text, draw::TEXT, false)
    }

    /// Ports' marks and labels (inputs red and orange, the output green), once.
    fn port_marks(&self, path: String, v: &EvaluationView, pos: Option<Vec<[f32; 2]>>) -> Result<(), Error> {
        let ports = v.ports();
        let colours: Vec<Rgba> =
            ports.iter().enumerate().map(|(k, &i)| if i == v.output { OUTPUT } else { INPUT[k % 2] }).collect();
        let names: Vec<String> = ports
            .iter()
            .enumerate()
            .map(|(k, &i)| if i == v.output { format!("out {i}") } else { format!("in {} ({i})", ["A", "B"][k % 2]) })
            .collect();
        let mut p = rerun::Points2D::update_fields()
            .with_radii(ports.iter().map(|&i| 0.4 * v.radius[i] as f32).collect::<Vec<_>>())
            .with_colors(colours)
            .with_labels(names)
            .with_show_labels(true)
            .with_draw_order(ORDER_PORTS);
        if let Some(pos) = pos {
            p = p.with_positions(pos);
        }
        self.put2d(path, &p)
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
    /// case the box and walls, the disks' radii and colours, the ports'
    /// marks, the legend and the signals' names. Uses the view's packing
    /// fields and case labels only.
    pub fn log_packing(&self, v: &EvaluationView) -> Result<(), Error> {
        self.send_layout(&layout::evaluation(&v.labels, v.with_modes), "time")?;
        let colours: Vec<Rgba> = v.bits.iter().map(|&b| material_colour(b)).collect();
        let radii = f32s(&v.radius);
        for label in &v.labels {
            let base = layout::case_entity(label);
            let packing = format!("{base}/packing");
            self.box_lines(&packing, v.lx, v.ly)?;
            // Disks: radii and colours once; positions come in blocks of frames.
            self.put2d(
                format!("{packing}/disks"),
                &rerun::Points2D::update_fields()
                    .with_radii(radii.clone())
                    .with_colors(colours.clone())
                    .with_draw_order(ORDER_DISKS),
            )?;
            self.port_marks(format!("{packing}/ports"), v, None)?;
            self.legend(&packing, v, true, false)?;
            let names: Vec<String> = v
                .inputs
                .iter()
                .enumerate()
                .map(|(k, i)| format!("input {} ({i})", ["A", "B"][k % 2]))
                .chain([format!("output ({})", v.output)])
                .collect();
            let series_colours: Vec<Rgba> = (0..v.inputs.len()).map(|k| INPUT[k % 2]).chain([OUTPUT]).collect();
            self.static_(
                format!("{base}/signals"),
                &rerun::SeriesLines::new().with_names(names).with_colors(series_colours),
            )?;
        }
        Ok(())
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
        // The inputs' drives and the output, as the series of one plot.
        let k = b.drive.len() + 1;
        let values: Vec<f64> =
            (0..f.len()).flat_map(|j| b.drive.iter().map(move |d| d[j]).chain([b.output[j]])).collect();
        let cols = rerun::Scalars::new(values).columns(std::iter::repeat_n(k, f.len())).map_err(rr_err)?;
        self.rec.send_columns(format!("{base}/signals"), [time(), step()], cols).map_err(rr_err)
    }

    /// Log what is known once the run is over: per case the output
    /// spectrum with the drive frequency and the response at the drive;
    /// the modes and band gap; the truth table.
    pub fn log_results(&self, v: &EvaluationView) -> Result<(), Error> {
        for (label, c) in &v.cases {
            let base = layout::case_entity(label);
            self.spectrum(&format!("{base}/spectrum"), &c.spectrum, v.omega)?;
            self.response(&format!("{base}/response"), v, c)?;
        }
        if v.with_modes {
            self.modes(v)?;
        }
        let rows: Vec<draw::TruthRow> =
            v.cases.iter().map(|(l, c)| draw::TruthRow { label: l.clone(), gain: c.gain }).collect();
        let text = draw::truth_table(&v.scene, &v.genome, &rows, (&v.fitness.0, v.fitness.1), v.band_gap, v.omega);
        self.static_("evaluation", &rerun::TextDocument::from_markdown(text))
    }

    /// The output's spectrum as a plot with a log scale, and the drive
    /// frequency as a marked line in it.
    fn spectrum(&self, path: &str, spectrum: &(Vec<f64>, Vec<f64>), omega: f64) -> Result<(), Error> {
        let (w, m) = spectrum;
        let peak = m.iter().copied().filter(|x| x.is_finite()).fold(0.0, f64::max);
        let floor = m.iter().copied().filter(|&x| x > peak * 1e-8).fold(peak, f64::min);
        let plot = Plot {
            x: draw::Axis::linear("ω (angular frequency)", 0.0, 4.0 * omega),
            y: draw::Axis::log("|X(ω)| of the output", floor, peak),
            width: PLOT_W,
            height: 0.7 * PLOT_H,
        };
        self.axes(&format!("{path}/axes"), &plot, false)?;
        let line: Vec<[f32; 2]> = w.iter().zip(m).map(|(&w, &m)| plot.at(w, m.max(plot.y.lo))).collect();
        self.put2d(
            format!("{path}/output"),
            &rerun::LineStrips2D::new([line]).with_colors([OUTPUT]).with_radii([0.004]),
        )?;
        let (a, b) = (plot.at(omega, plot.y.lo), plot.at(omega, plot.y.hi));
        self.put2d(
            format!("{path}/drive_frequency"),
            &rerun::LineStrips2D::new([[a, b]]).with_colors([draw::DRIVE]).with_radii([0.004]),
        )?;
        let at = [b[0] + 0.1 * PLOT_W as f32, 0.8 * b[1]];
        self.labels(format!("{path}/drive_label"), &[(at, format!("drive ω = {omega:.4}"))], draw::DRIVE, false)
    }

    /// Each disk's response at the drive frequency: colour for the
    /// amplitude relative to the drive (log scale), an arrow for the phase.
    fn response(&self, path: &str, v: &EvaluationView, c: &CaseView) -> Result<(), Error> {
        let r = &c.response;
        if r.amplitude.len() != v.x0.len() {
            return Ok(());
        }
        self.box_lines(path, v.lx, v.ly)?;
        let a0 = if v.drive_amplitude > 0.0 { v.drive_amplitude } else { 1.0 };
        let rest = v.rest();
        let colours: Vec<Rgba> = r.amplitude.iter().map(|&a| draw::response_colour(a / a0)).collect();
        self.put2d(
            format!("{path}/disks"),
            &rerun::Points2D::new(rest.clone())
                .with_radii(f32s(&v.radius))
                .with_colors(colours)
                .with_draw_order(ORDER_DISKS),
        )?;
        let arrows: Vec<[f32; 2]> = r
            .phase
            .iter()
            .zip(&v.radius)
            .map(|(&p, &rad)| [(0.8 * rad * p.cos()) as f32, (0.8 * rad * p.sin()) as f32])
            .collect();
        self.put2d(
            format!("{path}/phase"),
            &rerun::Arrows2D::from_vectors(arrows)
                .with_origins(rest.clone())
                .with_colors([[255, 255, 255, 255]])
                .with_radii([0.003])
                .with_draw_order(ORDER_ARROWS),
        )?;
        let ports = v.ports();
        self.port_marks(format!("{path}/ports"), v, Some(ports.iter().map(|&i| rest[i]).collect()))?;
        // The contact network of the relaxed packing: a strip per contact,
        // as wide as the overlap, coloured by the contact's stiffness.
        let (lo, hi) = v.contact_stiffness_range();
        let (mut strips, mut widths, mut colours) = (Vec::new(), Vec::new(), Vec::new());
        for c in v.contacts().of(&rest) {
            for seg in draw::contact_segments(&c, rest[c.i], rest[c.j]) {
                strips.push(seg);
                widths.push(0.5 * c.overlap as f32);
                colours.push(draw::stiffness_colour(c.k, lo, hi));
            }
        }
        self.put2d(
            format!("{path}/contacts"),
            &rerun::LineStrips2D::new(strips).with_radii(widths).with_colors(colours).with_draw_order(ORDER_CONTACTS),
        )?;
        self.legend(path, v, false, true)?;
        // The colour scale to the right of the box, 1e-3 at the bottom.
        let rad = v.radius.first().copied().unwrap_or(0.05) as f32;
        let steps = 7;
        let x = v.lx as f32 + 2.0 * rad;
        let pos: Vec<[f32; 2]> =
            (0..steps).map(|k| [x, k as f32 * (v.ly as f32 - rad) / (steps - 1) as f32 + 0.5 * rad]).collect();
        let ratio = |k: usize| 10f64.powf(-draw::RESPONSE_DECADES * (1.0 - k as f64 / (steps - 1) as f64));
        self.put2d(
            format!("{path}/scale"),
            &rerun::Points2D::new(pos.clone())
                .with_radii([0.35 * rad])
                .with_colors((0..steps).map(|k| draw::response_colour(ratio(k))).collect::<Vec<_>>()),
        )?;
        let mut text: Vec<([f32; 2], String)> =
            (0..steps).step_by(2).map(|k| ([pos[k][0] + 2.2 * rad, pos[k][1]], format!("{:.0e}", ratio(k)))).collect();
        text.push(([x + rad, v.ly as f32 + 1.2 * rad], "|u|/A at ω; arrows: phase".into()));
        self.labels(format!("{path}/scale_text"), &text, draw::TEXT, false)
    }

    /// The eigenfrequencies against the mode index with the band gap and
    /// the drive frequency marked; the shapes of the modes nearest the
    /// drive and at the gap's edges as arrows.
    fn modes(&self, v: &EvaluationView) -> Result<(), Error> {
        let f = v.eigenfrequencies.clone().unwrap_or_default();
        let top = f.iter().copied().fold(v.omega, f64::max);
        let plot = Plot {
            x: draw::Axis::linear("mode index", 0.0, f.len().max(1) as f64 + 1.0),
            y: draw::Axis::linear("eigenfrequency ω", 0.0, 1.05 * top),
            width: PLOT_W,
            height: PLOT_H,
        };
        let path = "modes/frequencies";
        self.axes(&format!("{path}/axes"), &plot, false)?;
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
        let (a, b) = (plot.at(plot.x.lo, v.omega), plot.at(plot.x.hi, v.omega));
        self.put2d(
            format!("{path}/drive_frequency"),
            &rerun::LineStrips2D::new([[a, b]])
                .with_colors([draw::DRIVE])
                .with_radii([0.003])
                .with_labels([format!("drive ω = {:.4}", v.omega)])
                .with_show_labels(true),
        )?;
        let n = v.x0.len();
        let rest = v.rest();
        for (role, k) in draw::picked_modes(&f, v.band_gap, v.omega) {
            let base = format!("modes/shape/{role}");
            self.put2d(
                format!("{base}/disks"),
                &rerun::Points2D::new(rest.clone())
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
                    .with_draw_order(ORDER_DISKS),
            )?;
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
            self.put2d(
                format!("{base}/arrows"),
                &rerun::Arrows2D::from_vectors(vectors.iter().map(|u| [(scale * u[0]) as f32, (scale * u[1]) as f32]))
                    .with_origins(rest.clone())
                    .with_colors([[255, 255, 255, 255]])
                    .with_radii([0.004])
                    .with_draw_order(ORDER_ARROWS),
            )?;
            let r = v.radius.first().copied().unwrap_or(0.05) as f32;
            let title = [([0.5 * v.lx as f32, v.ly as f32 + 1.6 * r], format!("mode {} · ω = {:.4}", k + 1, f[k]))];
            self.labels(format!("{base}/title"), &title, draw::TEXT, false)?;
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
        self.axes(&format!("{path}/axes"), &plot, true)?;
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
                self.box_lines(&path, v.lx, v.ly)?;
                self.legend(&path, v, true, false)?;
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
            let ports = v.ports();
            if ports.iter().all(|&i| i < pos.len()) {
                self.port_marks(format!("{path}/ports"), v, Some(ports.iter().map(|&i| pos[i]).collect()))?;
            }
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
