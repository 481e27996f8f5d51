//! Recordings: round trips, the golden file, damaged and foreign files,
//! third-party decoding, and re-scoring.

mod common;

use common::Scratch;
use grainlogic::recording::analyse::{analyse, AnalyseOptions};
use grainlogic::recording::rescore::FitnessExpr;
use grainlogic::recording::{Recorder, Recording};
use grainlogic::scene::Case;
use grainlogic::{Evaluator, Genome, Options, Scene};
use std::path::Path;
use std::process::Command;

/// Evaluate and record; returns the live evaluation (with its traces).
fn record(preset: &str, genome: Option<&str>, path: &Path, every: usize) -> grainlogic::Evaluation {
    let ev = Evaluator::new(Scene::load(preset).unwrap());
    let g = genome.map(|g| ev.genome(g).unwrap()).unwrap_or_else(|| Genome::example(ev.scene()));
    let mut rec = Recorder::create(path, every, &ev.loaded, &g).unwrap();
    let mut e = ev
        .evaluate(&g, Options { modes: true, keep_traces: true, observer: Some(&mut rec), ..Options::default() })
        .unwrap();
    let traces = e.traces.clone();
    rec.finish(&ev, &e, traces.as_ref()).unwrap();
    e.seconds = 0.0;
    e
}

#[test]
fn a_full_rate_recording_round_trips_exactly() {
    let d = Scratch::new("rec-roundtrip");
    let path = d.join("r.mcap");
    let live = record("and-stiffness", None, &path, 1);
    assert!(!grainlogic::io::temp_name(&path).exists(), "no temporary file is left");
    let rec = Recording::read(&path).unwrap();
    let scene = rec.scene.as_ref().unwrap();
    assert_eq!(scene.genome, live.genome);
    assert_eq!(scene.preset, "and-stiffness");
    assert_eq!(scene.toml, Scene::load("and-stiffness").unwrap().source);
    let p = rec.packing.as_ref().unwrap();
    assert_eq!(p.x, live.relaxed.x);
    assert_eq!(p.y, live.relaxed.y);
    let traces = live.traces.as_ref().unwrap();
    for (case, out) in &traces.output {
        let frames = &rec.frames[case.label()];
        assert_eq!(frames.len(), 10_000, "every step of case {}", case.label());
        assert_eq!(frames.iter().map(|f| f.step).collect::<Vec<_>>(), (0..10_000).collect::<Vec<u64>>());
        // Positions round-trip bit for bit.
        let recorded: Vec<u64> = frames.iter().map(|f| f.x[27].to_bits()).collect();
        assert_eq!(recorded, out.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        assert!((frames[5].time - 5.0 * live.dt).abs() < 1e-15);
        assert_eq!(rec.drives[case.label()].len(), 10_000);
    }
    let modes = rec.modes.as_ref().unwrap();
    assert_eq!(Some(modes.frequencies.clone()), live.eigenfrequencies);
    // Reading only the signals (drive positions and the output picked out of
    // the encoded messages) gives what decoding every message gives.
    let signals = Recording::read_signals(&path).unwrap();
    assert_eq!(signals.inputs, rec.inputs);
    assert_eq!(signals.amplitudes, rec.amplitudes);
    assert_eq!(signals.outputs, rec.outputs);
    assert_eq!(signals.inputs["11"].len(), 2);
    assert_eq!(signals.inputs["11"][0].len(), 10_000);
    // The analyser, from the file alone, gives the live result.
    let a = analyse(&signals, AnalyseOptions::default()).unwrap();
    for (k, g) in live.gains.iter() {
        assert!((a.gains[k] - g).abs() <= 1e-12 * g.abs(), "{k:?}: {} vs live {g}", a.gains[k]);
    }
    assert!((a.fitness.value - live.fitness.value).abs() <= 1e-12 * live.fitness.value.abs());
    assert_eq!(a.band_gap, live.band_gap);
    assert_eq!(a.work.steps, 0, "the analyser simulates nothing");
}

#[test]
fn every_compression_level_reads_back_the_same_and_fast_levels_take_effect() {
    let d = Scratch::new("rec-levels");
    let ev = Evaluator::new(Scene::load("and-mass").unwrap());
    let g = Genome::example(ev.scene());
    let mut sizes = Vec::new();
    let mut outputs = Vec::new();
    for (k, level) in [None, Some(1), Some(-5)].into_iter().enumerate() {
        let path = d.join(format!("{k}.mcap"));
        let mut rec = Recorder::create_with_level(&path, 2, &ev.loaded, &g, level).unwrap();
        let e = ev.evaluate(&g, Options { observer: Some(&mut rec), ..Options::default() }).unwrap();
        rec.finish(&ev, &e, None).unwrap();
        sizes.push(std::fs::metadata(&path).unwrap().len());
        outputs.push(Recording::read_signals(&path).unwrap().outputs);
    }
    assert!(outputs.iter().all(|o| o == &outputs[0] && o["11"].len() == 5000));
    // zstd at level 1 compresses more than its fast level -5, which still compresses.
    assert!(sizes[1] < sizes[2] && sizes[2] < sizes[0], "sizes (none, 1, -5): {sizes:?}");
}

#[test]
fn decimated_recordings_keep_every_kth_step() {
    let d = Scratch::new("rec-decimated");
    let path = d.join("r.mcap");
    let live = record("xor-mass", None, &path, 10);
    let rec = Recording::read(&path).unwrap();
    assert_eq!(rec.frames["11"].len(), 1000);
    assert!(rec.frames["11"].iter().all(|f| f.step % 10 == 0));
    assert_eq!(rec.evaluation.as_ref().unwrap().record_every, 10);
    let a = analyse(&rec, AnalyseOptions::default()).unwrap();
    let rel = (a.gains[Case::C11] - live.gains[Case::C11]).abs() / live.gains[Case::C11];
    assert!(rel < 0.1 && rel > 0.0, "a decimated recording measures close to, not exactly, the live gain ({rel:.3e})");
}

#[test]
fn the_golden_recordings_read_to_their_values() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/golden");
    // golden-v1: written before the drive messages carried the output (its
    // signals are read from the frames); golden-v1-drive-output: with it.
    for (name, output_in_drive) in [("golden-v1", false), ("golden-v1-drive-output", true)] {
        let file = dir.join(format!("{name}.mcap"));
        let rec = Recording::read(&file).unwrap();
        assert_eq!(rec.scene.as_ref().unwrap().schema_version, 1);
        assert_eq!(rec.drives["11"][0].output.is_some(), output_in_drive, "{name}");
        let a = analyse(&rec, AnalyseOptions::default()).unwrap();
        let want: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{name}.expected.json"))).unwrap()).unwrap();
        for c in Case::ALL {
            let k = c.gain_key();
            assert_eq!(a.gains[c], want["gains"][k].as_f64().unwrap(), "{name} {k}");
        }
        assert_eq!(a.fitness.value, want["fitness"]["value"].as_f64().unwrap(), "{name}");
        assert_eq!(a.band_gap.unwrap().width, want["band_gap"]["width"].as_f64().unwrap(), "{name}");
        assert_eq!(a.genome, want["genome"].as_str().unwrap());
        // Reading only the signals gives the same values.
        let s = analyse(&Recording::read_signals(&file).unwrap(), AnalyseOptions::default()).unwrap();
        assert_eq!(s.gains, a.gains, "{name}");
        assert_eq!(s.fitness.value, a.fitness.value, "{name}");
    }
    // golden-v1-steady: a steady evaluation (every case periodic, refined
    // over levels), its frames every 5th step; its gains, error estimates
    // and fitness read from its solves.
    let file = dir.join("golden-v1-steady.mcap");
    let want: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("golden-v1-steady.expected.json")).unwrap()).unwrap();
    for rec in [Recording::read(&file).unwrap(), Recording::read_signals(&file).unwrap()] {
        let a = analyse(&rec, AnalyseOptions::default()).unwrap();
        assert_eq!(serde_json::to_value(a.gains).unwrap(), want["gains"]);
        assert_eq!(a.fitness.value, want["fitness"]["value"].as_f64().unwrap());
        assert_eq!(serde_json::to_value(&a.steady).unwrap(), want["steady"]);
        assert!(rec.orbits.values().all(|o| o.len() >= 2), "refined over levels");
    }
}

#[test]
fn damaged_and_foreign_files_give_clear_errors() {
    let d = Scratch::new("rec-damaged");
    let good = d.join("good.mcap");
    record("and-mass", None, &good, 5);
    let bytes = std::fs::read(&good).unwrap();
    // Truncated: the intact messages stay readable; strict reading says what is wrong.
    let cut = d.join("truncated.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = Recording::read(&cut).unwrap_err().to_string();
    assert!(err.contains("truncated.mcap") && (err.contains("truncated") || err.contains("corrupt")), "{err}");
    let (partial, problem) = Recording::read_lenient(&cut).unwrap();
    assert!(problem.is_some());
    assert!(partial.scene.is_some() && partial.messages > 10, "intact messages are read: {}", partial.messages);
    // Corrupt bytes in the middle.
    let mut bad = bytes.clone();
    let mid = bad.len() / 2;
    for b in &mut bad[mid..mid + 64] {
        *b ^= 0x5a;
    }
    let corrupt = d.join("corrupt.mcap");
    std::fs::write(&corrupt, &bad).unwrap();
    let err = Recording::read(&corrupt).unwrap_err().to_string();
    assert!(err.contains("corrupt.mcap"), "{err}");
    // Not MCAP at all.
    let text = d.join("text.mcap");
    std::fs::write(&text, "hello").unwrap();
    assert!(Recording::read(&text).unwrap_err().to_string().contains("not an MCAP file"));
    // A valid MCAP file of someone else's.
    let foreign = d.join("foreign.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&foreign).unwrap())).unwrap();
        let s = w.add_schema("robot.Pose", "jsonschema", b"{}").unwrap();
        let c = w.add_channel(s, "/pose", "json", &Default::default()).unwrap();
        let h = mcap::records::MessageHeader { channel_id: c, sequence: 1, log_time: 1, publish_time: 1 };
        w.write_to_known_channel(&h, b"{\"x\":1}").unwrap();
        w.finish().unwrap();
    }
    let err = Recording::read(&foreign).unwrap_err().to_string();
    assert!(err.contains("foreign.mcap") && err.contains("not a grainlogic recording"), "{err}");
    // The command line reports them and exits non-zero, without a panic.
    for f in [&cut, &corrupt, &text, &foreign] {
        let out = Command::new(env!("CARGO_BIN_EXE_grainlogic")).arg("analyse").arg(f).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success()
                && !stderr.contains("panicked")
                && stderr.contains(f.file_name().unwrap().to_str().unwrap()),
            "{stderr}"
        );
    }
}

#[test]
fn hostile_sizes_trailing_bytes_and_special_files_are_typed_errors() {
    use grainlogic::error::RecordingProblem;
    let d = Scratch::new("rec-hostile");
    let golden = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/golden/golden-v1.mcap")).unwrap();
    let problem = |path: &Path, signals: bool| {
        let r = if signals { Recording::read_signals(path) } else { Recording::read(path) };
        match r.unwrap_err() {
            grainlogic::Error::Recording { path: p, problem } => {
                assert!(p.ends_with(path.file_name().unwrap().to_str().unwrap()), "{p}");
                problem
            }
            other => panic!("not a recording error: {other}"),
        }
    };
    // The first chunk claims 64 GiB uncompressed (the u64 at byte 66): refused
    // by the size limit before anything is allocated for it.
    let mut huge = golden.clone();
    huge[66..74].copy_from_slice(&(1u64 << 36).to_le_bytes());
    let path = d.join("huge.mcap");
    std::fs::write(&path, &huge).unwrap();
    for signals in [false, true] {
        let p = problem(&path, signals);
        assert!(matches!(p, RecordingProblem::Corrupt { .. }), "{p}");
        assert!(std::error::Error::source(&p).is_some(), "the mcap error is its source");
    }
    // Bytes after the end magic are named, not taken for a cut-short file.
    let mut trailing = golden.clone();
    trailing.extend_from_slice(b"garbage");
    let path = d.join("trailing.mcap");
    std::fs::write(&path, &trailing).unwrap();
    let p = problem(&path, false);
    assert!(p.to_string().contains("after end magic"), "{p}");
    // A file cut short is truncated.
    let path = d.join("cut.mcap");
    std::fs::write(&path, &golden[..golden.len() - 100]).unwrap();
    assert!(matches!(problem(&path, false), RecordingProblem::Truncated { .. }));
    // A folder or a FIFO is refused without waiting on it.
    assert!(matches!(problem(&d, false), RecordingProblem::NotMcap));
    #[cfg(unix)]
    {
        let fifo = d.join("fifo.mcap");
        let made = Command::new("mkfifo").arg(&fifo).status().map(|s| s.success()).unwrap_or(false);
        if made {
            assert!(matches!(problem(&fifo, true), RecordingProblem::NotMcap));
        }
    }
}

#[test]
fn a_third_party_reader_decodes_a_fresh_recording() {
    let python = std::env::var("GRAINLOGIC_PYTHON").ok();
    let python = match python {
        Some(p) => p,
        None => {
            assert!(std::env::var("CI").is_err(), "CI must provide GRAINLOGIC_PYTHON (see .ci/run)");
            eprintln!("skipped: set GRAINLOGIC_PYTHON to a python with tools/requirements.txt installed");
            return;
        }
    };
    let d = Scratch::new("rec-python");
    // A run's recording, and a steady evaluation's (its gains read from the
    // orbit topics, a periodic orbit's extrapolated over its levels).
    for (preset, genome, frames) in [
        ("and-mass", "001011100001101011111001011010", 10_000),
        ("and-mass-steady", "101011010110100000010100001111", 0),
    ] {
        let path = d.join(format!("{preset}.mcap"));
        let live = record(preset, Some(genome), &path, 1);
        let frames = if frames == 0 { live.steps } else { frames };
        let tool = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/decode_recording.py");
        let out = Command::new(&python)
            .arg(tool)
            .arg(&path)
            .arg("--json")
            .output()
            .unwrap_or_else(|e| panic!("GRAINLOGIC_PYTHON={python} does not run ({e}); .ci/run installs it"));
        let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success(), "{preset}: {said}");
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let g = v["G11"].as_f64().unwrap();
        let want = live.gains[Case::C11];
        assert!((g - want).abs() < 1e-9 * want, "{preset}: numpy G11 {g} vs {want}");
        assert_eq!(v["frames"], frames, "{preset}");
        assert_eq!(v["particles"], 30);
    }
}

#[test]
fn a_recording_of_a_superposed_drive_analyses_to_the_gains_at_each_frequency() {
    let d = Scratch::new("rec-two-frequencies");
    let mut scene = Scene::load("and-mass").unwrap().scene;
    scene.drive.more = vec![grainlogic::scene::Component { omega: 10.5, amplitude: 0.005 }];
    scene.measurement.estimator = grainlogic::scene::Estimator::LockIn;
    let file = d.join("two.toml");
    std::fs::write(&file, scene.to_toml()).unwrap();
    let path = d.join("two.mcap");
    let live = record(file.to_str().unwrap(), None, &path, 1);
    assert_eq!(live.frequencies.len(), 2);
    let rec = Recording::read(&path).unwrap();
    let e = rec.evaluation.as_ref().unwrap();
    assert_eq!((e.drive_omegas.clone(), e.drive_amplitudes.clone()), (vec![7.0, 10.5], vec![0.01, 0.005]));
    // The recorded drive is the superposition, as the run set it.
    let x0 = rec.packing.as_ref().unwrap().x[scene.ports.inputs[0]];
    for n in [0, 1, 777, 9999] {
        let t = n as f64;
        let want = x0 + 0.01 * (((7.0 * live.dt) * t).sin() + 0.5 * ((10.5 * live.dt) * t).sin());
        let got = rec.inputs["10"][0][n];
        assert!((got - want).abs() < 1e-15, "step {n}: drive {got}, superposition {want}");
    }
    // The analyser, from the file alone, gives the live gains at each frequency.
    let a = analyse(&rec, AnalyseOptions::default()).unwrap();
    assert_eq!(a.frequencies.len(), 2);
    for (x, y) in a.frequencies.iter().zip(&live.frequencies) {
        assert_eq!(x.omega, y.omega);
        for (k, g) in y.gains.iter() {
            assert!((x.gains[k] - g).abs() <= 1e-12 * g.abs(), "omega {} {k:?}: {} vs live {g}", x.omega, x.gains[k]);
        }
    }
    // gain(case, omega) reads the second frequency against its own drive.
    let g = FitnessExpr::parse("gain(\"10\", 10.5)").unwrap().eval(&rec).unwrap();
    let want = live.frequencies[1].gains[Case::C10];
    assert!((g - want).abs() <= 1e-12 * want, "gain(10, 10.5) = {g}, live {want}");
}

#[test]
fn a_recording_with_a_bias_disk_or_three_inputs_analyses_to_every_cases_gain() {
    let d = Scratch::new("rec-ports");
    let mut biased = Scene::load("and-mass").unwrap().scene;
    biased.ports.bias = vec![3];
    biased.fitness.objectives = vec!["nand@7".into(), "G00".into()];
    let mut three = Scene::load("and-mass").unwrap().scene;
    three.ports.inputs = vec![1, 3, 5];
    for (name, scene, cases) in [("bias", biased, 4), ("three", three, 7)] {
        let file = d.join(format!("{name}.toml"));
        std::fs::write(&file, scene.to_toml()).unwrap();
        let path = d.join(format!("{name}.mcap"));
        let live = record(file.to_str().unwrap(), None, &path, 1);
        assert_eq!(live.gains.len(), cases, "{name}");
        let rec = Recording::read(&path).unwrap();
        let p = rec.packing.as_ref().unwrap();
        assert_eq!(p.bias, scene.ports.bias.iter().map(|&i| i as u32).collect::<Vec<_>>(), "{name}");
        assert_eq!(rec.outputs.len(), cases, "{name}: every case recorded (more than four run in two groups)");
        // Case 00 drives only the bias: its drive messages name it, driven.
        if name == "bias" {
            assert_eq!(rec.amplitudes["00"], vec![0.0, 0.0, 0.01]);
            assert_eq!(rec.amplitudes["10"], vec![0.01, 0.0, 0.01]);
        }
        let a = analyse(&rec, AnalyseOptions::default()).unwrap();
        for (c, g) in live.gains.iter() {
            assert!((a.gains[c] - g).abs() <= 1e-12 * g.abs(), "{name} {c:?}: {} vs live {g}", a.gains[c]);
        }
        assert_eq!(a.fitness.value.to_bits(), live.fitness.value.to_bits(), "{name}");
        // The scene's objectives, recomputed from the recorded signals.
        assert_eq!(a.objectives.len(), live.objectives.len(), "{name}: {:?}", a.objective_error);
        for (x, y) in a.objectives.iter().zip(&live.objectives) {
            assert!((x - y).abs() <= 1e-12 * y.abs(), "{name}: objective {x} vs live {y}");
        }
        if name == "bias" {
            assert_eq!(a.objectives.len(), 2, "nand@7 and G00");
        }
        // rescore's CSV has a column per recorded case, in canonical order.
        let top = if name == "bias" { "G00" } else { "G111" };
        let out = Command::new(env!("CARGO_BIN_EXE_grainlogic"))
            .args(["rescore", "--fitness", top, "--format", "csv"])
            .arg(&path)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8(out.stdout).unwrap();
        let lines: Vec<Vec<&str>> = text.lines().map(|l| l.split(',').collect()).collect();
        // Canonical order: the keys' sorted order reversed (G11, G10, G01, G00).
        let mut want: Vec<(Case, f64)> = live.gains.iter().collect();
        want.reverse();
        let keys: Vec<&str> = want.iter().map(|(c, _)| c.gain_key()).collect();
        assert_eq!(lines[0][3..3 + cases], keys[..], "{name}: {text}");
        for (k, &(_, g)) in want.iter().enumerate() {
            let v: f64 = lines[1][3 + k].parse().unwrap();
            assert!((v - g).abs() <= 1e-12 * g.abs(), "{name} {}: {v} vs {g}", keys[k]);
        }
    }
}

#[test]
fn rescore_ranks_recordings_by_a_new_expression() {
    let d = Scratch::new("rec-rescore");
    let genomes =
        ["010101111111000110101110111110", "001011100001101011111001011010", "111000111000111000111000111000"];
    let mut live = Vec::new();
    for (k, g) in genomes.iter().enumerate() {
        live.push(record("and-mass", Some(g), &d.join(format!("{k}.mcap")), 2));
    }
    let files = grainlogic::recording::analyse::recording_files(&[d.to_path_buf()]).unwrap();
    assert_eq!(files.len(), 3);
    let expr = FitnessExpr::parse("G10 + G01 - 2 * G11").unwrap();
    let (rows, bad) = grainlogic::recording::rescore::rescore(&files, &expr);
    assert!(bad.is_empty(), "{bad:?}");
    assert_eq!(rows.len(), 3);
    assert!(rows.windows(2).all(|w| w[0].value >= w[1].value));
    for r in &rows {
        let g = &r.gains;
        assert!((r.value - (g[Case::C10] + g[Case::C01] - 2.0 * g[Case::C11])).abs() < 1e-12);
        assert_eq!(r.rank, rows.iter().position(|x| x.file == r.file).unwrap() + 1);
    }
    // gain(case, omega) at the drive frequency is the gain itself; at twice it, a harmonic.
    let rec = Recording::read(&files[0]).unwrap();
    let at_drive = FitnessExpr::parse("gain(\"11\", 7.0)").unwrap().eval(&rec).unwrap();
    let g11 = analyse(&rec, AnalyseOptions::default()).unwrap().gains[Case::C11];
    assert!((at_drive - g11).abs() < 1e-12 * g11);
    let harmonic = FitnessExpr::parse("gain(\"11\", 14.0) / G11").unwrap().eval(&rec).unwrap();
    assert!(harmonic.is_finite() && harmonic > 0.0 && harmonic < 1.0, "second harmonic ratio {harmonic}");
    // Clear errors.
    assert!(FitnessExpr::parse("G12 + 1").err().unwrap().to_string().contains("G12"));
    assert!(FitnessExpr::parse("(G11 + 2").err().unwrap().to_string().contains("syntax"));
    assert!(FitnessExpr::parse("frobnicate(G11)").err().unwrap().to_string().contains("frobnicate"));
    let out = Command::new(env!("CARGO_BIN_EXE_grainlogic"))
        .args(["rescore", "--fitness", "G11", "--top", "2", "--format", "csv"])
        .arg(&d)
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(String::from_utf8(out.stdout).unwrap().lines().count(), 3, "header and two rows");
}

#[test]
fn the_signals_are_read_without_the_trajectory_chunks() {
    let d = Scratch::new("rec-signals");
    let path = d.join("r.mcap");
    record("and-mass", None, &path, 1);
    let pristine = Recording::read_signals(&path).unwrap();
    // Damage the middle of every chunk that holds only frames (found from the
    // file's own chunk index, with the mcap crate).
    let mut bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let frames = |c: &u16| summary.channels[c].topic.ends_with("/frames");
    let mut damaged = 0;
    for c in &summary.chunk_indexes {
        if !c.message_index_offsets.is_empty() && c.message_index_offsets.keys().all(frames) {
            let at = (c.chunk_start_offset + c.chunk_length / 2) as usize;
            bytes[at] ^= 0xff;
            damaged += 1;
        }
    }
    assert!(damaged >= 3, "frames are written in chunks of their own ({damaged} found)");
    let broken = d.join("broken.mcap");
    std::fs::write(&broken, &bytes).unwrap();
    // The signals, from the drive messages, are unaffected...
    let signals = Recording::read_signals(&broken).unwrap();
    assert_eq!(signals.outputs, pristine.outputs);
    assert_eq!(signals.inputs, pristine.inputs);
    assert_eq!(signals.outputs["11"].len(), 10_000);
    // ... while reading the frames finds the damage.
    let err = Recording::read(&broken).unwrap_err().to_string();
    assert!(err.contains("broken.mcap") && err.to_lowercase().contains("chunk"), "{err}");
}

#[test]
fn a_recording_of_several_outputs_analyses_to_each_outputs_gains() {
    let d = Scratch::new("rec-outputs");
    let mut scene = Scene::load("and-mass").unwrap().scene;
    scene.ports.more_outputs = vec![25, 20];
    let file = d.join("outputs.toml");
    std::fs::write(&file, scene.to_toml()).unwrap();
    let path = d.join("outputs.mcap");
    let live = record(file.to_str().unwrap(), None, &path, 1);
    assert_eq!(live.frequencies.len(), 3, "one reading per output");
    for every in [1, 4] {
        let path = if every == 1 { path.clone() } else { d.join("decimated.mcap") };
        if every > 1 {
            record(file.to_str().unwrap(), None, &path, every);
        }
        for rec in [Recording::read(&path).unwrap(), Recording::read_signals(&path).unwrap()] {
            assert_eq!(rec.packing.as_ref().unwrap().more_outputs, vec![25, 20]);
            assert_eq!(rec.more_outputs["11"].len(), 2);
            let a = analyse(&rec, AnalyseOptions::default()).unwrap();
            assert_eq!(a.frequencies.iter().map(|f| f.output).collect::<Vec<_>>(), [Some(27), Some(25), Some(20)]);
            for (got, want) in a.frequencies.iter().zip(&live.frequencies) {
                for (c, g) in want.gains.iter() {
                    let v = got.gains[c];
                    if every == 1 {
                        assert!((v - g).abs() <= 1e-12 * g.abs(), "output {:?} {c:?}: {v} vs live {g}", got.output);
                    } else {
                        // Every fourth step: the paper estimator's peaks are
                        // sampled coarser, still the same to a few parts in 1e3.
                        assert!((v - g).abs() <= 1e-2 * g.abs(), "every {every}: {:?} {c:?}: {v} vs {g}", got.output);
                    }
                }
            }
            // Re-scored at another output by gain(case, omega, output).
            let e = FitnessExpr::parse("gain(11, 7, 20) / gain(10, 7, 25)").unwrap();
            let want = live.frequencies[2].gains[Case::C11] / live.frequencies[1].gains[Case::C10];
            let tol = if every == 1 { 1e-11 } else { 2e-2 };
            assert!((e.eval(&rec).unwrap() / want - 1.0).abs() <= tol, "every {every}");
            let err = FitnessExpr::parse("gain(11, 7, 21)").unwrap().eval(&rec).unwrap_err().to_string();
            assert!(err.contains("output 21") && err.contains("[27, 25, 20]"), "{err}");
        }
    }
}

/// A steady evaluation's recording: each case's solves on its orbit topic
/// (a periodic orbit's at every refinement level, at twice the steps each
/// time; an aperiodic case's last periods), and its first solve's stretch
/// replayed as frames and drive. The analyser, from the file alone, reads
/// the gains, error estimates and fitness exactly as the evaluation did,
/// and re-scoring applies the fitness's rule for aperiodic cases.
#[test]
fn a_steady_recording_analyses_to_the_evaluation_exactly() {
    let d = Scratch::new("rec-steady");
    let path = d.join("steady.mcap");
    // The preset's example design: one periodic case, two aperiodic.
    let live = record("and-mass-steady", None, &path, 1);
    let info = live.steady.as_ref().unwrap();
    let status = |s: &str| info.iter().filter(|(_, c)| c.status == s).count();
    assert!(status("periodic") >= 1 && status("aperiodic") >= 1, "{info:?}");
    let rec = Recording::read(&path).unwrap();
    let n = live.steps as u64;
    for (label, c) in info {
        let orbit = &rec.orbits[label.as_str()];
        let frames = &rec.frames[label.as_str()];
        match c.status.as_str() {
            "periodic" => {
                assert!(orbit.len() >= 2, "{label}: refined over levels");
                for (k, o) in orbit.iter().enumerate() {
                    assert_eq!((o.level as usize, o.steps_per_period, o.periods), (k, n << k, 1));
                    assert_eq!(o.output.len() as u64, n << k);
                }
                assert_eq!(orbit.last().unwrap().steps_per_period, c.steps_per_period as u64);
                // The frames replay the first solve's period as lanes of
                // the dynamics: its output, up to their rounding.
                assert_eq!(frames.len() as u64, n);
                let out = &rec.outputs[label.as_str()];
                let amp = rec.amplitudes[label.as_str()].iter().cloned().fold(0.0, f64::max);
                for (a, b) in out.iter().zip(&orbit[0].output) {
                    assert!((a - b).abs() <= 1e-9 * amp, "{label}: replayed {a}, solved {b}");
                }
            }
            "aperiodic" => {
                let periods = grainlogic::evaluate::steady::SPREAD_PERIODS as u64;
                assert_eq!(orbit.len(), 1);
                assert_eq!((orbit[0].steps_per_period, u64::from(orbit[0].periods)), (n, periods));
                assert_eq!(frames.len() as u64, periods * n);
            }
            s => panic!("{label}: unexpected status {s}"),
        }
    }
    // From the file alone: the same gains, errors and fitness, bit for bit.
    let signals = Recording::read_signals(&path).unwrap();
    assert_eq!(signals.orbits, rec.orbits);
    let a = analyse(&signals, AnalyseOptions::default()).unwrap();
    assert_eq!(a.gains, live.gains);
    assert_eq!(a.fitness, live.fitness);
    assert_eq!(a.steady, live.steady);
    assert_eq!(a.estimator, "steady");
    assert_eq!(a.work.steps, 0, "the analyser simulates nothing");
    // Re-scored by the fitness's own expression, the recorded fitness: the
    // lowest corner of the aperiodic cases' error bars, below the value of
    // their central gains.
    let and = FitnessExpr::parse("2 * G11 / (G10 + G01)").unwrap();
    let v = and.eval(&signals).unwrap();
    assert!((v - live.fitness.value).abs() <= 1e-12 * live.fitness.value, "{v} vs {}", live.fitness.value);
    let g = &live.gains;
    assert!(v < 2.0 * g[Case::C11] / (g[Case::C10] + g[Case::C01]));
    // The viewer's live path gathers the same recording in memory.
    let ev = Evaluator::new(Scene::load("and-mass-steady").unwrap());
    let (e, mem) = grainlogic::recording::in_memory(&ev, &Genome::example(ev.scene()), false, None).unwrap();
    let m = analyse(&mem, AnalyseOptions::default()).unwrap();
    assert_eq!((m.gains, m.steady), (e.gains, e.steady));
    // Its signals are the replayed frames', as the file holds them.
    assert_eq!((&mem.inputs, &mem.outputs, &mem.amplitudes), (&rec.inputs, &rec.outputs, &rec.amplitudes));
    assert_eq!(mem.orbits, rec.orbits);
}

/// Damaged solves are named errors, never gains.
#[test]
fn a_steady_recording_with_missing_or_altered_solves_is_a_clear_error() {
    let d = Scratch::new("rec-steady-bad");
    let path = d.join("steady.mcap");
    let live = record("and-mass-steady", None, &path, 1);
    let good = Recording::read_signals(&path).unwrap();
    let periodic = live.steady.as_ref().unwrap().iter().find(|(_, c)| c.status == "periodic").unwrap().0.clone();
    let fails = |what: &str, change: &dyn Fn(&mut Recording), want: &[&str]| {
        let mut rec = good.clone();
        change(&mut rec);
        let err =
            analyse(&rec, AnalyseOptions::default()).err().unwrap_or_else(|| panic!("{what}: analysed")).to_string();
        assert!(err.contains("steady.mcap"), "{what}: {err}");
        for w in want {
            assert!(err.contains(w), "{what}: {err} lacks {w}");
        }
    };
    let topic = format!("/case/{periodic}/orbit");
    fails("no solves", &|r| drop(r.orbits.remove(&periodic)), &[&topic, "incomplete"]);
    fails("a level lost", &|r| drop(r.orbits.get_mut(&periodic).unwrap().remove(1)), &[&topic, "level"]);
    fails(
        "a short signal",
        &|r| {
            r.orbits.get_mut(&periodic).unwrap()[0].output.pop();
        },
        &[&topic, "samples"],
    );
    fails(
        "a level's steps not doubled",
        &|r| {
            let o = &mut r.orbits.get_mut(&periodic).unwrap()[1];
            o.steps_per_period += 2;
            o.output.extend([0.0, 0.0]);
        },
        &[&topic, "twice the steps"],
    );
    fails("a NaN sample", &|r| r.orbits.get_mut(&periodic).unwrap()[0].output[3] = f64::NAN, &[&topic, "finite"]);
    fails(
        "an unknown status",
        &|r| r.orbits.get_mut(&periodic).unwrap().iter_mut().for_each(|o| o.status = "chaotic".into()),
        &[&topic, "chaotic"],
    );
    fails(
        "a negative drive",
        &|r| r.orbits.get_mut(&periodic).unwrap().iter_mut().for_each(|o| o.amplitude[0] = -1.0),
        &[&topic, "amplitudes"],
    );
    fails(
        "a drive the scene does not have",
        &|r| {
            let e = r.evaluation.as_mut().unwrap();
            (e.drive_omegas, e.drive_amplitudes) = (vec![e.omega, 1.5 * e.omega], vec![e.amplitude, e.amplitude]);
        },
        &["/scene", "2 component(s)"],
    );
    fails("a huge claimed length", &|r| r.orbits.get_mut(&periodic).unwrap()[0].steps_per_period = u64::MAX, &[&topic]);
}
