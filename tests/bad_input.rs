//! Bad input from the committed corpus (`tests/data/bad/`) and made on the
//! spot: each is refused with an error that names the file, the key or flag
//! and the value, a non-zero exit and no panic; no NaN is ranked.

mod common;

use common::Scratch;
use std::path::Path;
use std::process::{Command, Output};

fn grainlogic(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_grainlogic")).args(args).output().expect("the binary runs")
}

/// The command fails, without a panic, and its error names every needle.
fn fails_with(args: &[&str], needles: &[&str]) {
    let out = grainlogic(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?} should fail with exit 2: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: error should mention {n:?}: {err}");
    }
}

/// The `# expect: a | b` line of a corpus file: what its error must name.
fn expected(text: &str) -> Vec<String> {
    let line = text.lines().find_map(|l| l.strip_prefix("# expect:")).expect("a corpus file says what it expects");
    line.split('|').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect()
}

#[test]
fn every_bad_scene_of_the_corpus_is_refused_naming_file_key_and_value() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad/scenes");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    assert!(files.len() >= 15, "the corpus holds {} scenes", files.len());
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let mut needles = expected(&text);
        let name = f.file_name().unwrap().to_str().unwrap().to_string();
        needles.push(name.clone());
        // The library says it...
        let err = grainlogic::Scene::load(f.to_str().unwrap()).expect_err(&name).to_string();
        for n in &needles {
            assert!(err.contains(n.as_str()), "{name}: error should mention {n:?}: {err}");
        }
        // ... and so does every command that takes a scene.
        let path = f.to_str().unwrap();
        let refs: Vec<&str> = needles.iter().map(String::as_str).collect();
        fails_with(&["evaluate", "--scene", path], &refs);
        fails_with(&["scene", "show", path], &refs);
    }
}

#[test]
fn counts_beyond_the_limits_are_refused_before_any_work() {
    let d = Scratch::new("bad-counts");
    let out = d.to_str().unwrap();
    fails_with(&["random-search", "--samples", "18446744073709551615", "--out", out], &["--samples", "10000000"]);
    fails_with(&["evolve", "--population", "18446744073709551615", "--out", out], &["--population", "100000"]);
    fails_with(&["evolve", "--generations", "99999999999", "--out", out], &["--generations"]);
    fails_with(&["evolve", "--replicates", "99999999999", "--out", out], &["--replicates"]);
    fails_with(&["evaluate", "--tolerance", "nan"], &["--tolerance", "integration.tolerance", "NaN"]);
    fails_with(&["evaluate", "--tolerance", "-1e-3"], &["--tolerance", "integration.tolerance", "-0.001"]);
    fails_with(&["evaluate", "--twin", "-1e-12"], &["--twin", "positive length", "-0.000000000001"]);
    fails_with(&["evaluate", "--scene", "and-mass-steady", "--twin", "1e-9"], &["--twin", "steady", "lock-in"]);
    #[cfg(unix)]
    {
        let fifo = d.join("scene.toml");
        if Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success()) {
            fails_with(&["evaluate", "--scene", fifo.to_str().unwrap()], &["scene.toml", "not a regular file"]);
        }
    }
    assert!(!d.join("samples.jsonl").exists(), "nothing was written");
}

#[test]
fn recorded_values_out_of_range_and_non_finite_scores_are_refused() {
    let d = Scratch::new("bad-recorded");
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/golden/golden-v1-drive-output.mcap");
    let golden = golden.to_str().unwrap();
    fails_with(&["analyse", golden, "--omega", "nan"], &["--omega", "NaN"]);
    fails_with(&["analyse", golden, "--omega", "-7", "--estimator", "lock-in"], &["--omega", "-7"]);
    // A gate recording without modes: band_gap reads NaN and is not ranked.
    let gate = d.join("gate.mcap");
    let rec = grainlogic(&[
        "evaluate",
        "--scene",
        "and-stiffness",
        "--record",
        gate.to_str().unwrap(),
        "--record-every",
        "100",
    ]);
    assert!(rec.status.success(), "{}", String::from_utf8_lossy(&rec.stderr));
    let out = grainlogic(&["rescore", gate.to_str().unwrap(), "--fitness", "band_gap"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("not a finite number") && err.contains("gate.mcap"), "{err}");
    for expr in ["1.0/0.0", "math::ln(-1)"] {
        let out = grainlogic(&["rescore", golden, "--fitness", expr, "--format", "json"]);
        let rows: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
        assert!(rows.as_array().is_none_or(|r| r.is_empty()), "{expr} ranked: {rows}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("not a finite number"), "{expr}");
    }
}

#[test]
fn recordings_whose_messages_disagree_are_refused_by_the_analyser_and_the_replay() {
    use grainlogic::recording::analyse::{analyse, AnalyseOptions};
    use grainlogic::recording::Recording;
    use grainlogic::viewer::EvaluationView;
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/golden/golden-v1-drive-output.mcap");
    let good = Recording::read(&golden).unwrap();
    assert!(analyse(&good, AnalyseOptions::default()).is_ok());
    type Damage = Box<dyn Fn(&mut Recording)>;
    let damaged: Vec<(&str, Damage)> = vec![
        ("a port outside the packing", Box::new(|r| r.packing.as_mut().unwrap().output = 99)),
        ("fewer radii than disks", Box::new(|r| r.packing.as_mut().unwrap().radius.truncate(3))),
        ("fewer drive samples than output samples", Box::new(|r| r.inputs.get_mut("11").unwrap()[0].truncate(10))),
        ("a NaN drive amplitude", Box::new(|r| r.amplitudes.get_mut("10").unwrap()[0] = f64::NAN)),
        ("no input driven", Box::new(|r| r.amplitudes.get_mut("01").unwrap().iter_mut().for_each(|a| *a = 0.0))),
        ("a window above 1", Box::new(|r| r.evaluation.as_mut().unwrap().window = 2.0)),
        ("a window of 0", Box::new(|r| r.evaluation.as_mut().unwrap().window = 0.0)),
        ("a genome that is not 0/1", Box::new(|r| r.scene.as_mut().unwrap().genome = "x".repeat(30))),
    ];
    for (what, damage) in damaged {
        let mut rec = good.clone();
        damage(&mut rec);
        let err = analyse(&rec, AnalyseOptions::default()).expect_err(what).to_string();
        assert!(err.contains("golden-v1-drive-output.mcap"), "{what}: {err}");
        assert!(EvaluationView::from_recording(rec, Default::default()).is_err(), "{what}: replayed");
    }
    // A frame with fewer positions than disks: the analyser does not read
    // frames, the replay does and refuses it.
    let mut rec = good.clone();
    let frames = rec.frames.values_mut().next().expect("the golden recording has frames");
    frames[0].x.truncate(5);
    frames[0].y.truncate(5);
    let err = EvaluationView::from_recording(rec, Default::default()).expect_err("short frame").to_string();
    assert!(err.contains("golden-v1-drive-output.mcap") && err.contains("one position per disk"), "{err}");
}

/// A short evolution into `out`, with `extra` flags.
fn small_evolution(out: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["evolve", "--scene", "and-stiffness", "--population", "6", "--generations", "6"];
    args.extend(["--replicates", "1", "--seed", "3", "--out", out.to_str().unwrap()]);
    args.extend(extra);
    grainlogic(&args)
}

#[test]
fn a_random_search_whose_files_were_not_written_together_is_refused() {
    let d = Scratch::new("bad-random-set");
    let out = d.join("rs");
    let run =
        grainlogic(&["random-search", "--scene", "and-stiffness", "--samples", "8", "--out", out.to_str().unwrap()]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(grainlogic(&["report", out.to_str().unwrap()]).status.success());
    // As if a later run had been killed after writing its samples and
    // before its summary.
    let samples = out.join("samples.jsonl");
    let text = std::fs::read_to_string(&samples).unwrap();
    std::fs::write(&samples, text.lines().skip(1).map(|l| format!("{l}\n")).collect::<String>()).unwrap();
    fails_with(&["report", out.to_str().unwrap()], &["samples.jsonl", "summary.json", "interrupted"]);
}

/// The lines of a corpus table: tab-separated fields, `#` lines skipped.
fn table(name: &str) -> Vec<Vec<String>> {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad").join(name)).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .map(|l| l.split('\t').map(String::from).collect())
        .collect()
}

fn needles(field: &str) -> Vec<&str> {
    field.split('|').map(str::trim).filter(|s| !s.is_empty()).collect()
}

#[test]
fn every_bad_genome_and_expression_of_the_corpus_is_refused_clearly() {
    let genomes = table("genomes.tsv");
    assert!(genomes.len() >= 6);
    for row in &genomes {
        let (scene, genome) = (row[0].as_str(), row[1].as_str());
        let mut want = needles(&row[2]);
        want.push(genome.trim());
        fails_with(&["evaluate", "--scene", scene, "--genome", genome], &want);
    }
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/golden/golden-v1-drive-output.mcap");
    let expressions = table("expressions.tsv");
    assert!(expressions.len() >= 8);
    for row in &expressions {
        fails_with(&["rescore", golden.to_str().unwrap(), "--fitness", &row[0]], &needles(&row[1]));
    }
}

/// The damage an `edit:` row of recordings.tsv names, applied to the golden
/// recording's bytes.
fn damaged_golden(edit: &str) -> Vec<u8> {
    let g = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/golden/golden-v1.mcap")).unwrap();
    let mid = g.len() / 2;
    match edit {
        "cut-half" => g[..mid].to_vec(),
        "cut-footer" => g[..g.len() - 100].to_vec(),
        "xor-middle" => {
            let mut b = g.clone();
            b[mid..mid + 64].iter_mut().for_each(|x| *x ^= 0x5a);
            b
        }
        // The first chunk's uncompressed size (the u64 at byte 66).
        "chunk-size-64GiB" => {
            let mut b = g.clone();
            b[66..74].copy_from_slice(&(1u64 << 36).to_le_bytes());
            b
        }
        "trailing-garbage" => [g.as_slice(), b"garbage"].concat(),
        "empty" => Vec::new(),
        "text" => b"hello, not a recording\n".to_vec(),
        other => panic!("recordings.tsv: unknown edit {other}"),
    }
}

#[test]
fn every_damaged_or_foreign_recording_of_the_corpus_is_refused_by_every_reader() {
    let d = Scratch::new("bad-recordings-corpus");
    let rows = table("recordings.tsv");
    assert!(rows.len() >= 20);
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad/recordings");
    let rrd = d.join("replay.rrd");
    for row in &rows {
        let path = match row[0].strip_prefix("edit:") {
            Some(edit) => {
                let p = d.join(format!("{edit}.mcap"));
                std::fs::write(&p, damaged_golden(edit)).unwrap();
                p
            }
            None => corpus.join(&row[0]),
        };
        let file = path.to_str().unwrap();
        let mut want = needles(&row[1]);
        want.push(file);
        fails_with(&["analyse", file], &want);
        fails_with(&["rescore", file, "--fitness", "G11"], &want);
        if cfg!(feature = "rerun") {
            fails_with(&["replay", file, "--rerun", &format!("save:{}", rrd.display())], &want);
        }
    }
    // The corpus's own base: the same scene recorded afresh reads and
    // analyses, so each file above fails by its one damage alone.
    let base = d.join("base.mcap");
    let scene = corpus.join("tiny.toml");
    let rec = grainlogic(&[
        "evaluate",
        "--scene",
        scene.to_str().unwrap(),
        "--record",
        base.to_str().unwrap(),
        "--record-every",
        "10",
    ]);
    assert!(rec.status.success(), "{}", String::from_utf8_lossy(&rec.stderr));
    let out = grainlogic(&["analyse", base.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn every_edited_or_lost_checkpoint_is_refused_by_resume_and_nothing_is_deleted() {
    let d = Scratch::new("bad-checkpoint-corpus");
    let out = d.join("run");
    let run = |extra: &[&str]| small_evolution(&out, extra);
    assert!(run(&["--stop-after", "2"]).status.success());
    let rep = out.join("replicate-0");
    let ckpt = rep.join("checkpoint.json");
    let pristine = std::fs::read_to_string(&ckpt).unwrap();
    let evaluations = std::fs::read_to_string(rep.join("evaluations.jsonl")).unwrap();
    let rows = table("checkpoints.tsv");
    assert!(rows.len() >= 10);
    for row in &rows {
        let (pointer, value) = (row[0].as_str(), row[1].as_str());
        let text = if pointer == "(file)" {
            value.replace("\\n", "\n")
        } else {
            let mut v: serde_json::Value = serde_json::from_str(&pristine).unwrap();
            let new: serde_json::Value = serde_json::from_str(value).expect("checkpoints.tsv: a JSON value");
            *v.pointer_mut(pointer).unwrap_or_else(|| panic!("checkpoints.tsv: no {pointer}")) = new;
            serde_json::to_string_pretty(&v).unwrap()
        };
        std::fs::write(&ckpt, text).unwrap();
        let mut want = needles(&row[2]);
        want.push("checkpoint.json");
        let o = run(&["--resume"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{pointer} = {value} resumed: {err}");
        assert!(!err.contains("panicked"), "{pointer} = {value}: {err}");
        for n in &want {
            assert!(err.contains(n), "{pointer} = {value}: the error should name {n:?}: {err}");
        }
        assert_eq!(std::fs::read_to_string(rep.join("evaluations.jsonl")).unwrap(), evaluations, "{pointer}");
    }
    // A lost checkpoint beside the results: an error, and the results stay.
    std::fs::remove_file(&ckpt).unwrap();
    let o = run(&["--resume"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("checkpoint.json") && err.contains("missing"), "{err}");
    assert_eq!(std::fs::read_to_string(rep.join("evaluations.jsonl")).unwrap(), evaluations);
    // A checkpoint of version 1, written before checkpoints had a digest,
    // still resumes, to the end.
    let mut v: serde_json::Value = serde_json::from_str(&pristine).unwrap();
    v["version"] = 1.into();
    v.as_object_mut().unwrap().remove("digest");
    std::fs::write(&ckpt, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let o = run(&["--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
