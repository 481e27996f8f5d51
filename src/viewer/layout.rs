//! The viewer's default layout (Rerun's blueprint), described as plain
//! data: which views there are, what each shows (its origin entity and
//! the entities under it) and how they are arranged. `rerun.rs` turns it
//! into a blueprint; tests check that every entity a view names is logged.

use super::draw::MODE_ROLES;

/// What a view draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A 2D scene: packings and the plots drawn as lines and points.
    Spatial2D,
    /// Scalars against a timeline.
    TimeSeries,
    /// A Markdown document.
    Text,
}

/// A panel of the layout.
#[derive(Debug, Clone, PartialEq)]
pub enum Panel {
    /// A view of the entity tree at `origin`.
    View {
        /// What it draws.
        kind: Kind,
        /// Its title.
        name: String,
        /// Its origin entity: the view shows it and everything under it.
        origin: String,
    },
    /// Panels side by side, with their shares of the width.
    Row(Vec<Panel>, Vec<f32>),
    /// Panels one above another, with their shares of the height, and a
    /// name for the tab it is shown in.
    Column(Vec<Panel>, Vec<f32>, Option<String>),
    /// Panels as tabs.
    Tabs(Vec<Panel>),
}

impl Panel {
    fn view(kind: Kind, name: String, origin: String) -> Panel {
        Panel::View { kind, name, origin }
    }

    fn row(panels: Vec<Panel>) -> Panel {
        let n = panels.len();
        Panel::Row(panels, vec![1.0; n])
    }

    /// Every view in the layout: (kind, name, origin).
    pub fn views(&self) -> Vec<(Kind, &str, &str)> {
        match self {
            Panel::View { kind, name, origin } => vec![(*kind, name, origin)],
            Panel::Row(p, _) | Panel::Column(p, _, _) | Panel::Tabs(p) => p.iter().flat_map(Panel::views).collect(),
        }
    }

    /// The views' origins: the entity trees the layout shows.
    pub fn entities(&self) -> Vec<String> {
        self.views().iter().map(|v| v.2.to_string()).collect()
    }
}

/// The entity of case `label`, under which its packing, signals, spectrum
/// and response are logged.
pub fn case_entity(label: &str) -> String {
    format!("case/{label}")
}

/// The entity of an evolution's replicate `r`.
pub fn replicate_entity(r: usize) -> String {
    format!("evolve/replicate_{r}")
}

/// The layout of an evaluation with cases `labels`: per case its packing
/// side by side, beneath them the drive and output signals, then the
/// output spectra, and at the bottom the truth table, each case's response
/// at the drive frequency and (with modes) the eigenfrequencies and mode
/// shapes.
pub fn evaluation(labels: &[String], with_modes: bool) -> Panel {
    let per_case = |kind: Kind, title: &str, sub: &str| {
        labels
            .iter()
            .map(|l| Panel::view(kind, format!("{title} · case {l}"), format!("{}/{sub}", case_entity(l))))
            .collect::<Vec<_>>()
    };
    let packings = Panel::row(per_case(Kind::Spatial2D, "packing", "packing"));
    let signals = Panel::row(per_case(Kind::TimeSeries, "drive and output", "signals"));
    let spectra = Panel::row(per_case(Kind::Spatial2D, "output spectrum", "spectrum"));
    let responses = Panel::Tabs(per_case(Kind::Spatial2D, "response at the drive", "response"));
    let table = Panel::view(Kind::Text, "truth table".into(), "evaluation".into());
    let mut bottom = vec![table, responses];
    if with_modes {
        bottom.push(Panel::view(Kind::Spatial2D, "eigenfrequencies".into(), "modes/frequencies".into()));
        bottom.push(Panel::Tabs(
            MODE_ROLES
                .iter()
                .map(|role| {
                    Panel::view(
                        Kind::Spatial2D,
                        format!("mode shape: {}", role.replace('_', " ")),
                        format!("modes/shape/{role}"),
                    )
                })
                .collect(),
        ));
    }
    Panel::Column(vec![packings, signals, spectra, Panel::row(bottom)], vec![3.0, 2.0, 2.0, 3.0], None)
}

/// The layout of an evolution of `replicates` replicates, a tab each: best
/// and mean fitness in one plot beside the population's ages and fitnesses,
/// then the best design and its gains per generation.
pub fn evolution(replicates: usize) -> Panel {
    let tab = |r: usize| {
        let base = replicate_entity(r);
        let view = |kind: Kind, title: &str, sub: &str| {
            Panel::view(kind, format!("replicate {r}: {title}"), format!("{base}/{sub}"))
        };
        Panel::Column(
            vec![
                Panel::row(vec![
                    view(Kind::TimeSeries, "best and mean fitness", "fitness"),
                    view(Kind::Spatial2D, "age and fitness of the population", "age_fitness"),
                ]),
                Panel::row(vec![
                    view(Kind::Spatial2D, "best design", "best_design"),
                    view(Kind::TimeSeries, "the best design's gains", "best_gains"),
                ]),
            ],
            vec![1.0, 1.0],
            Some(format!("replicate {r}")),
        )
    };
    if replicates == 1 {
        return tab(0);
    }
    Panel::Tabs((0..replicates).map(tab).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_evaluation_layout_has_a_view_of_each_kind_per_case() {
        let labels: Vec<String> = ["11", "10", "01"].iter().map(|s| s.to_string()).collect();
        let p = evaluation(&labels, true);
        let views = p.views();
        let named = |s: &str| views.iter().filter(|v| v.1.starts_with(s)).count();
        assert_eq!(named("packing · case"), 3);
        assert_eq!(named("drive and output"), 3);
        assert_eq!(named("output spectrum"), 3);
        assert_eq!(named("response at the drive"), 3);
        assert_eq!(named("mode shape"), 3);
        assert_eq!(named("truth table"), 1);
        assert!(p.entities().contains(&"case/10/packing".to_string()));
        assert!(p.entities().contains(&"case/01/signals".to_string()));
        let without = evaluation(&labels, false);
        assert!(!without.entities().iter().any(|e| e.starts_with("modes")));
        assert_eq!(evolution(3).views().len(), 12);
        assert!(evolution(1).entities().contains(&"evolve/replicate_0/fitness".to_string()));
    }
}
