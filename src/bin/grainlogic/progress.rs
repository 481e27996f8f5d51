//! Progress on a terminal while a search runs, and the viewer fed per
//! generation.

use grainlogic::search::{GenerationLog, Observer};
use grainlogic::viewer::Viewer;
use grainlogic::Evaluator;

/// Progress bars on a terminal; nothing otherwise.
pub struct Bars {
    multi: indicatif::MultiProgress,
    bar: Option<(String, indicatif::ProgressBar)>,
    started: std::time::Instant,
    evaluations: usize,
    /// Whether designs whose objectives cannot be computed were reported.
    warned_unscored: bool,
}

impl Bars {
    pub fn new() -> Bars {
        Bars {
            multi: indicatif::MultiProgress::new(),
            bar: None,
            started: std::time::Instant::now(),
            evaluations: 0,
            warned_unscored: false,
        }
    }

    fn bar(&mut self, key: String, len: usize, template: &str) -> &indicatif::ProgressBar {
        if self.bar.as_ref().is_none_or(|(k, _)| *k != key) {
            if let Some((_, b)) = self.bar.take() {
                b.finish();
            }
            let b = self.multi.add(indicatif::ProgressBar::new(len as u64));
            b.set_style(indicatif::ProgressStyle::with_template(template).expect("valid template"));
            self.started = std::time::Instant::now();
            self.evaluations = 0;
            self.bar = Some((key, b));
        }
        &self.bar.as_ref().unwrap().1
    }

    pub fn finish(&mut self) {
        if let Some((_, b)) = self.bar.take() {
            b.finish();
        }
    }
}

impl Observer for Bars {
    fn samples(&mut self, done: usize, total: usize) {
        let b = self.bar(
            format!("random {total}"),
            total,
            "random search {bar:40} {pos}/{len} samples, {per_sec}, ETA {eta}",
        );
        b.set_position(done as u64);
    }

    fn generation(&mut self, replicate: usize, log: &GenerationLog, total: usize) {
        let key = format!("replicate {replicate} {total}");
        let evals = log.evaluations;
        let b = self.bar(key, total, "replicate {prefix} {bar:30} gen {pos}/{len} | {msg} | ETA {eta}").clone();
        self.evaluations += evals;
        let rate = self.evaluations as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
        b.set_prefix(replicate.to_string());
        b.set_position(log.generation as u64 + 1);
        b.set_message(format!("best {:.4} | {:.0} evals/s", log.best_fitness, rate));
        if let (Some(why), false) = (&log.unscored_example, self.warned_unscored) {
            self.warned_unscored = true;
            self.multi.suspend(|| {
                eprintln!(
                    "replicate {replicate}, generation {}: {} design(s) whose objectives cannot be computed rank \
                     last (first: {why})",
                    log.generation, log.unscored
                )
            });
        }
    }
}

/// Progress bars plus, per generation, the viewer.
pub struct ViewerObserver<'a> {
    pub bars: &'a mut Bars,
    pub viewer: &'a Viewer,
    pub ev: &'a Evaluator,
    pub error: Option<grainlogic::Error>,
}

impl Observer for ViewerObserver<'_> {
    fn generation(&mut self, replicate: usize, log: &GenerationLog, total: usize) {
        self.bars.generation(replicate, log, total);
        let view = grainlogic::viewer::design_view(self.ev, &log.best_genome);
        let r = view.and_then(|v| self.viewer.log_generation(replicate, log, Some(&v)));
        if let Err(e) = r {
            self.error.get_or_insert(e);
        }
    }
}
