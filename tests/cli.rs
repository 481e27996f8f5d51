//! The command line as a user meets it: presets, round trips, JSON keys,
//! work counters, and clear errors for bad input.

mod common;

use common::Scratch;
use std::process::{Command, Output};

fn grainlogic(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_grainlogic")).args(args).output().expect("runs")
}

fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn scene_list_names_the_five_presets() {
    let out = grainlogic(&["scene", "list"]);
    let text = String::from_utf8(out.stdout).unwrap();
    for p in ["and-mass", "and-stiffness", "xor-mass", "xor-stiffness", "bandgap-mass"] {
        assert!(text.lines().any(|l| l.starts_with(p)), "{p} missing from: {text}");
    }
}

#[test]
fn scene_show_gives_a_file_with_identical_results() {
    let dir = Scratch::new("cli-shown");
    for p in ["and-stiffness", "xor-mass", "bandgap-mass"] {
        let shown = grainlogic(&["scene", "show", p]);
        assert!(shown.status.success());
        let file = dir.write(&format!("{p}.toml"), &String::from_utf8(shown.stdout).unwrap());
        let a = json(&grainlogic(&["evaluate", "--scene", p, "--format", "json", "--modes"]));
        let b = json(&grainlogic(&["evaluate", "--scene", file.to_str().unwrap(), "--format", "json", "--modes"]));
        for key in ["gains", "fitness", "band_gap", "relaxed", "work", "eigenfrequencies"] {
            assert_eq!(a[key], b[key], "{p}: {key} differs between the preset and its shown file");
        }
    }
}

#[test]
fn evaluate_json_has_the_documented_keys() {
    let v = json(&grainlogic(&["evaluate", "--scene", "xor-mass", "--format", "json"]));
    for key in ["scene", "genome", "omega", "gains", "fitness", "band_gap", "relaxed", "work", "seconds"] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    for g in ["G11", "G10", "G01"] {
        assert!(v["gains"][g].as_f64().unwrap() > 0.0);
    }
    assert_eq!(v["fitness"]["name"], "xor-ness");
    assert!(v["band_gap"].is_null(), "no modes were asked for");
    assert_eq!(v["work"]["eigensolves"], 0);
    assert_eq!(v["work"]["cases"], 3);
    assert_eq!(v["work"]["steps"], 30000);
    assert_eq!(v["relaxed"]["x"].as_array().unwrap().len(), 30);
    let with_modes = json(&grainlogic(&["evaluate", "--scene", "xor-mass", "--format", "json", "--modes"]));
    assert_eq!(with_modes["work"]["eigensolves"], 1);
    let gap = &with_modes["band_gap"];
    let (w, lo, hi) = (gap["width"].as_f64().unwrap(), gap["low"].as_f64().unwrap(), gap["high"].as_f64().unwrap());
    assert!((hi - lo - w).abs() < 1e-12 && w > 0.0);
}

#[test]
fn a_fitness_on_g11_alone_simulates_one_case() {
    let shown = String::from_utf8(grainlogic(&["scene", "show", "and-mass"]).stdout).unwrap();
    let text = shown.replace("kind = \"and-ness\"", "kind = \"g11\"");
    assert_ne!(text, shown);
    let dir = Scratch::new("cli-g11");
    let file = dir.write("g11.toml", &text);
    let v = json(&grainlogic(&["evaluate", "--scene", file.to_str().unwrap(), "--format", "json"]));
    assert_eq!(v["work"]["cases"], 1);
    assert_eq!(v["work"]["steps"], 10000);
    assert_eq!(v["gains"].as_object().unwrap().keys().collect::<Vec<_>>(), vec!["G11"]);
    let full = json(&grainlogic(&["evaluate", "--scene", "and-mass", "--format", "json"]));
    assert_eq!(v["gains"]["G11"], full["gains"]["G11"], "one case alone gives the same gain as in a batch");
}

fn fails_with(args: &[&str], needles: &[&str]) {
    let out = grainlogic(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} should fail");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: error should mention {n:?}: {err}");
    }
}

#[test]
fn bad_scene_files_fail_clearly() {
    let cases = [
        ("syntax.toml", "[lattice\nrows = 3\n", vec!["syntax.toml", "line 1"]),
        ("unknown.toml", "[drive]\nomegaa = 3.0\n", vec!["unknown.toml", "omegaa"]),
        ("negative.toml", "[drive]\namplitude = -0.1\n", vec!["negative.toml", "drive.amplitude", "-0.1"]),
        ("negative-int.toml", "[lattice]\nrows = -3\n", vec!["negative-int.toml", "rows", "-3"]),
        ("wrong-type.toml", "[integration]\ndt = \"fast\"\n", vec!["wrong-type.toml", "fast", "auto"]),
        ("empty-value.toml", "[drive]\nomega =\n", vec!["empty-value.toml", "omega"]),
        ("port.toml", "[ports]\noutput = 99\n", vec!["port.toml", "ports.output", "99"]),
        ("zero-omega.toml", "[drive]\nomega = 0.0\n", vec!["zero-omega.toml", "drive.omega"]),
    ];
    let dir = Scratch::new("cli-bad");
    for (name, text, needles) in cases {
        let f = dir.write(name, text);
        fails_with(&["evaluate", "--scene", f.to_str().unwrap()], &needles);
    }
    fails_with(&["evaluate", "--scene", "/no/such/scene.toml"], &["/no/such/scene.toml", "no such file"]);
    for eps in ["nan", "0", "-1e-12", "inf"] {
        fails_with(&["evaluate", "--scene", "and-mass", &format!("--twin={eps}")], &["--twin", "positive length"]);
    }
}

#[test]
fn bad_genomes_fail_clearly() {
    fails_with(&["evaluate", "--genome", "0101"], &["0101", "4 characters", "30"]);
    fails_with(&["evaluate", "--genome", "01010111111100011010111011111x"], &["character 29", "'x'"]);
    fails_with(
        &["evaluate", "--scene", "bandgap-mass", "--genome", "010101111111000110101110111110"],
        &["10 zeros", "exactly 9"],
    );
}

#[test]
fn benchmark_counts_below_their_minimum_fail_clearly() {
    fails_with(&["bench", "throughput", "--evaluations", "0"], &["--evaluations", "'0'"]);
    fails_with(&["bench", "throughput", "--repeat", "0"], &["--repeat", "'0'"]);
    fails_with(&["bench", "recording", "--evaluations", "0"], &["--evaluations", "'0'"]);
    fails_with(&["bench", "recording", "--repeat", "0"], &["--repeat", "'0'"]);
    fails_with(&["bench", "viewer", "--evaluations", "0"], &["--evaluations", "'0'"]);
    fails_with(&["bench", "accuracy", "--genomes", "1"], &["--genomes", "'1'"]);
    fails_with(&["bench", "eigenvalues", "--matrices", "0"], &["--matrices", "'0'"]);
    fails_with(&["bench", "eigenvalues", "--size", "1"], &["--size 1", "between 2 and 1024"]);
    fails_with(&["bench", "eigenvalues", "--size", "5000"], &["--size 5000", "between 2 and 1024"]);
}

#[test]
fn bench_eigenvalues_finds_the_radius_each_matrix_was_built_with() {
    let out = grainlogic(&["bench", "eigenvalues", "--size", "3,20", "--matrices", "4", "--format", "json"]);
    let rows = json(&out);
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.iter().map(|r| r["size"].as_u64().unwrap()).collect::<Vec<_>>(), [3, 20]);
    for r in rows {
        assert_eq!(r["matrices"], 4);
        for key in ["error", "nalgebra_error"] {
            let e = r[key].as_f64().unwrap();
            assert!(e < 1e-12, "{key} {e:e} in {r}");
        }
        assert!(r["ms"].as_f64().unwrap() > 0.0 && r["ratio"].as_f64().unwrap() > 0.0, "{r}");
    }
}

#[test]
fn analyse_reads_a_folder_as_the_recordings_in_it() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/recordings/golden");
    let files = [
        format!("{dir}/golden-v1.mcap"),
        format!("{dir}/golden-v1-drive-output.mcap"),
        format!("{dir}/golden-v1-steady.mcap"),
    ];
    let folder = grainlogic(&["analyse", dir, "--format", "json"]);
    let named = grainlogic(&["analyse", &files[0], &files[1], &files[2], "--format", "json"]);
    let (mut a, mut b) = (json(&folder), json(&named));
    // Everything but the wall time is the same.
    for v in a.as_array_mut().unwrap().iter_mut().chain(b.as_array_mut().unwrap()) {
        v.as_object_mut().unwrap().remove("seconds");
    }
    assert_eq!(a.as_array().unwrap().len(), 3);
    assert_eq!(a, b);
    assert!(a[0]["gains"]["G11"].as_f64().unwrap() > 0.0);
    let empty = Scratch::new("cli-empty");
    fails_with(&["analyse", empty.to_str().unwrap()], &["no .mcap recordings found in", empty.to_str().unwrap()]);
}

#[test]
fn evaluate_draws_a_steady_designs_figures_on_request() {
    let d = common::Scratch::new("cli-plot");
    let dir = d.join("figures");
    let out = Command::new(env!("CARGO_BIN_EXE_grainlogic"))
        .args(["evaluate", "--scene", "and-xor-mass-steady", "--genome", "110000101100101111010101111111", "--plot"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("omega = 7 + 10.5 (superposed)"), "{text}");
    assert!(text.contains("at omega 10.5"), "{text}");
    for f in ["design.json", "packing.svg", "packing.png", "spectrum.png", "response.svg", "response.png"] {
        assert!(dir.join(f).metadata().is_ok_and(|m| m.len() > 0), "{f} written");
    }
    // The design file holds the gains at both frequencies and each case's orbit.
    let design: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("design.json")).unwrap()).unwrap();
    let freqs = design["evaluation"]["frequencies"].as_array().unwrap();
    assert_eq!(freqs.iter().map(|f| f["omega"].as_f64().unwrap()).collect::<Vec<_>>(), vec![7.0, 10.5]);
    assert_eq!(design["output_signal"].as_object().unwrap().len(), 3);
    let svg = std::fs::read_to_string(dir.join("response.svg")).unwrap();
    assert!(svg.contains("drive omega = 7, 10.5"), "both drive frequencies marked");
}
