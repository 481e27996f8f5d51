//! `grainlogic report RUN_DIR`: the paper's kinds of figures, redrawn from a
//! run's files alone.

use crate::error::Error;
use crate::io;
use crate::output::plot;
use crate::search::{DesignFile, EvolveSummary, GenerationLog, RandomSummary, Record};
use std::path::{Path, PathBuf};

/// Write a random search's files: `samples.jsonl`, the histogram
/// (`histogram.svg`, `histogram.png`) and, last, `summary.json`, which
/// holds the digest of the samples it was written with: a write killed
/// part-way leaves files that [`read_random_search`] finds disagree.
/// Returns the summary as written.
pub fn write_random_search(dir: &Path, records: &[Record], summary: &RandomSummary) -> Result<RandomSummary, Error> {
    let samples = io::jsonl(records);
    io::write_atomic(&dir.join("samples.jsonl"), samples.as_bytes())?;
    let summary = RandomSummary { samples_digest: Some(io::digest(samples.as_bytes())), ..summary.clone() };
    plot::random_histogram(dir, records, &summary)?;
    io::write_json(&dir.join("summary.json"), &summary)?;
    Ok(summary)
}

/// A random search's `summary.json` and `samples.jsonl`, read back, or an
/// error if they were not written together.
pub fn read_random_search(dir: &Path) -> Result<(RandomSummary, Vec<Record>), Error> {
    let summary: RandomSummary = io::read_json(&dir.join("summary.json"))?;
    let path = dir.join("samples.jsonl");
    let bytes = std::fs::read(&path).map_err(|e| Error::Io { path: path.display().to_string(), source: e })?;
    if let Some(d) = &summary.samples_digest {
        if *d != io::digest(&bytes) {
            return Err(Error::Invalid(format!(
                "{}: not the samples {} was written with (digest {} against {d}): a write was interrupted; \
                 run the search again",
                path.display(),
                dir.join("summary.json").display(),
                io::digest(&bytes)
            )));
        }
    }
    Ok((summary, io::read_jsonl(&path)?))
}

/// Redraw every figure of a run folder (a random search, an evolution, or a
/// `paper` folder holding both); returns the files written.
pub fn report(dir: &Path) -> Result<Vec<PathBuf>, Error> {
    if !dir.is_dir() {
        return Err(Error::Invalid(format!("{}: not a folder", dir.display())));
    }
    let written = collect(dir)?;
    if written.is_empty() {
        return Err(Error::Invalid(format!(
            "{}: no run found (expected summary.json with samples.jsonl, or with replicate-*/ folders)",
            dir.display()
        )));
    }
    Ok(written)
}

fn collect(dir: &Path) -> Result<Vec<PathBuf>, Error> {
    let mut written = Vec::new();
    let accuracy = dir.join("accuracy.json");
    if accuracy.exists() {
        let r: crate::studies::accuracy::Report = io::read_json(&accuracy)?;
        plot::save(dir, "accuracy", &super::accuracy::plot(&r)?)?;
        written.extend(["accuracy.svg", "accuracy.png"].map(|f| dir.join(f)));
    }
    let summary = dir.join("summary.json");
    if dir.join("samples.jsonl").exists() && summary.exists() {
        let (s, records) = read_random_search(dir)?;
        plot::random_histogram(dir, &records, &s)?;
        written.extend(["histogram.svg", "histogram.png"].map(|f| dir.join(f)));
    } else if summary.exists() {
        let s: EvolveSummary = io::read_json(&summary)?;
        io::check_manifest(dir, &s.files, &summary)?;
        written.extend(evolution_figures(dir, &s)?);
    }
    let mut subdirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::Io { path: dir.display().to_string(), source: e })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir() && !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("replicate-")))
        .collect();
    subdirs.sort();
    for sub in subdirs {
        written.extend(collect(&sub)?);
    }
    Ok(written)
}

fn evolution_figures(dir: &Path, s: &EvolveSummary) -> Result<Vec<PathBuf>, Error> {
    let mut written = Vec::new();
    let mut logs: Vec<Vec<GenerationLog>> = Vec::new();
    for r in &s.replicates {
        let rdir = dir.join(format!("replicate-{}", r.replicate));
        logs.push(io::read_jsonl(&rdir.join("log.jsonl"))?);
    }
    let algorithm = match s.algorithm {
        crate::search::AlgorithmKind::Afpo => "AFPO",
        crate::search::AlgorithmKind::Nsga2 => "NSGA-II",
    };
    let title = format!("{}: {algorithm}, {} replicates of P = {}", s.scene, s.replicates.len(), s.population);
    plot::save(dir, "fitness", &plot::fitness_curves(&logs, &title, &s.fitness)?)?;
    written.extend(["fitness.svg", "fitness.png"].map(|f| dir.join(f)));
    if s.objectives.len() >= 2 {
        let names = (s.objectives[0].as_str(), s.objectives[1].as_str());
        let title = format!("{}: Pareto fronts, {} against {}", s.scene, names.1, names.0);
        plot::save(dir, "front", &plot::pareto_fronts(&logs, (0, 1), names, &title)?)?;
        written.extend(["front.svg", "front.png"].map(|f| dir.join(f)));
    }
    for r in &s.replicates {
        let rdir = dir.join(format!("replicate-{}", r.replicate));
        let best = rdir.join("best.json");
        if !best.exists() {
            continue;
        }
        let d: DesignFile = io::read_json(&best)?;
        let name = format!("{} replicate {} best", s.scene, r.replicate);
        plot::save(&rdir, "packing", &plot::packing(&d, &format!("{name}: {}", short_genome(&d.evaluation.genome)))?)?;
        plot::save(&rdir, "spectrum", &plot::spectrum(&d, &format!("{name}: vibrational spectrum"))?)?;
        written.extend(["packing.svg", "packing.png", "spectrum.svg", "spectrum.png"].map(|f| rdir.join(f)));
        written.extend(responses(&d, &rdir, &name)?);
    }
    Ok(written)
}

/// A genome for a figure's title: whole up to 40 bits, else its first and
/// last 16 bits around an ellipsis, with its sizes and ports shortened
/// alike (the full genome is in `design.json`).
fn short_genome(genome: &str) -> String {
    let cut = |bits: &str| {
        let c: Vec<char> = bits.chars().collect();
        if c.len() <= 40 {
            bits.to_string()
        } else {
            format!("{}…{}", c[..16].iter().collect::<String>(), c[c.len() - 16..].iter().collect::<String>())
        }
    };
    let (bits, ports) = genome.split_once(':').map_or((genome, None), |(b, p)| (b, Some(p)));
    let mut s: Vec<String> = bits.split('/').map(cut).collect::<Vec<_>>();
    let mut out = s.remove(0);
    for part in s {
        out.push('/');
        out.push_str(&part);
    }
    if let Some(p) = ports {
        out.push(':');
        out.push_str(p);
    }
    out
}

/// The figures of one design in `dir`: its packing, vibrational spectrum
/// and output response (`packing`, `spectrum`, `response`, each `.svg` and
/// `.png`), from a new evaluation with modes and signals, which is also
/// written as `design.json`. Returns the files written.
pub fn design(ev: &crate::Evaluator, genome: &str, dir: &Path) -> Result<Vec<PathBuf>, Error> {
    std::fs::create_dir_all(dir).map_err(|e| Error::Io { path: dir.display().to_string(), source: e })?;
    let d = crate::search::write_best_design(ev, genome, &dir.join("design.json"))?;
    let name = format!("{} {}", ev.scene().name, short_genome(genome));
    plot::save(dir, "packing", &plot::packing(&d, &name)?)?;
    plot::save(dir, "spectrum", &plot::spectrum(&d, &format!("{name}: vibrational spectrum"))?)?;
    let mut written = vec![dir.join("design.json")];
    written.extend(["packing.svg", "packing.png", "spectrum.svg", "spectrum.png"].map(|f| dir.join(f)));
    written.extend(responses(&d, dir, &name)?);
    Ok(written)
}

/// A design's response figures in `dir`: `response` for its first output,
/// `response-DISK` for each further one; none without signals.
fn responses(d: &DesignFile, dir: &Path, name: &str) -> Result<Vec<PathBuf>, Error> {
    let mut written = Vec::new();
    if d.output_signal.is_empty() {
        return Ok(written);
    }
    for k in 0..=d.more_outputs.len() {
        if k > 0 && d.more_output_signals.is_empty() {
            break;
        }
        let (file, title) = match k {
            0 => ("response".to_string(), format!("{name}: output response")),
            _ => {
                let disk = d.more_outputs[k - 1];
                (format!("response-{disk}"), format!("{name}: response of output {disk}"))
            }
        };
        plot::save(dir, &file, &plot::response(d, &title, k)?)?;
        written.extend(["svg", "png"].map(|e| dir.join(format!("{file}.{e}"))));
    }
    Ok(written)
}
