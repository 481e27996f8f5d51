//! The Rerun viewer's files: `--rerun save:` writes a valid .rrd with the
//! expected entities and frames, and a replay logs the same data as a live
//! evaluation.

mod common;

use common::Scratch;
use std::path::PathBuf;
use std::process::Command;

fn rerun_cli() -> Option<String> {
    match std::env::var("GRAINLOGIC_RERUN") {
        Ok(p) => {
            if let Err(e) = Command::new(&p).arg("--version").output() {
                panic!("GRAINLOGIC_RERUN={p} does not run ({e}); .ci/run installs it");
            }
            Some(p)
        }
        Err(_) => {
            assert!(std::env::var("CI").is_err(), "CI must provide GRAINLOGIC_RERUN (see .ci/run)");
            eprintln!("skipped: set GRAINLOGIC_RERUN to the rerun command of rerun-sdk==0.36.3");
            None
        }
    }
}

fn grainlogic(args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_grainlogic")).args(args).output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    out
}

/// `rerun rrd compare --unordered`: the live run logs its frames while it
/// simulates, the replay after reading them, so the same data in another
/// order.
fn same_data(rerun: &str, live: &std::path::Path, replay: &std::path::Path) {
    let out = Command::new(rerun).args(["rrd", "compare", "--unordered"]).arg(live).arg(replay).output().unwrap();
    assert!(
        out.status.success(),
        "live and replay differ: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Rows of `entity`'s chunks holding `component`, from `rerun rrd print --verbose`.
fn rows(text: &str, entity: &str, component: &str) -> usize {
    let column = format!("{entity}@{component}");
    text.lines()
        .filter(|l| l.contains(&format!(" - {entity} - ")) && l.contains(&column))
        .map(|l| {
            let n = l.split(" with ").nth(1).and_then(|r| r.split(' ').next()).unwrap();
            n.parse::<usize>().unwrap()
        })
        .sum()
}

/// The views of the blueprint in `file`: (name, origin) of each, and the
/// query of each view's contents, from `rerun rrd print -vvv`.
fn blueprint_views(text: &str) -> (Vec<(String, String)>, Vec<String>) {
    let (mut views, mut queries) = (Vec::new(), Vec::new());
    let mut chunk = "";
    for line in text.lines() {
        if line.starts_with("Chunk(") {
            chunk = line;
            continue;
        }
        if !chunk.contains(" - /view/") || !line.contains('┆') {
            continue;
        }
        let cells: Vec<&str> =
            line.trim_matches(|c| c == '│' || c == ' ').split('┆').map(|c| c.trim().trim_end_matches(" │")).collect();
        let last = cells.last().unwrap().trim();
        if !(last.starts_with('[') && last.ends_with(']')) {
            continue;
        }
        let inner = |c: &str| c.trim().trim_start_matches('[').trim_end_matches(']').to_string();
        if chunk.contains("/ViewContents") {
            queries.push(inner(last));
        } else if cells.len() >= 2 {
            views.push((inner(cells[cells.len() - 2]), inner(last)));
        }
    }
    (views, queries)
}

/// The blueprint in `file` holds the views of `layout` (names and
/// origins), each showing its origin's tree, and every origin is an entity
/// the recording logs.
fn check_blueprint(rerun: &str, file: &std::path::Path, layout: &grainlogic::viewer::layout::Panel) {
    let out = Command::new(rerun).args(["rrd", "print", "-vvv"]).arg(file).output().unwrap();
    assert!(out.status.success(), "rerun rrd print -vvv {}", file.display());
    let text = String::from_utf8_lossy(&out.stdout);
    let (views, queries) = blueprint_views(&text);
    let mut got: Vec<(String, String)> = views.clone();
    let mut want: Vec<(String, String)> =
        layout.views().iter().map(|v| (v.1.to_string(), format!("/{}", v.2))).collect();
    got.sort();
    want.sort();
    assert_eq!(got, want, "{}: the blueprint's views", file.display());
    assert_eq!(queries.len(), want.len());
    assert!(queries.iter().all(|q| q == "+ $origin/**"), "{queries:?}");
    let out = Command::new(rerun).args(["rrd", "print"]).arg(file).output().unwrap();
    let listing = String::from_utf8_lossy(&out.stdout);
    for (name, origin) in &views {
        assert!(
            listing.contains(&format!(" - {origin} - ")) || listing.contains(&format!(" - {origin}/")),
            "{}: view {name:?} shows {origin}, which nothing is logged under",
            file.display()
        );
    }
}

#[test]
fn saved_rrd_files_verify_and_replays_match_live_runs() {
    let Some(rerun) = rerun_cli() else { return };
    let d = Scratch::new("viewer-replay");
    let (live, mcap, replay) = (d.join("live.rrd"), d.join("run.mcap"), d.join("replay.rrd"));
    let g = "101010010001010100010110001000";
    let save = |p: &PathBuf| format!("save:{}", p.display());
    grainlogic(&["evaluate", "--scene", "and-stiffness", "--genome", g, "--modes", "--rerun", &save(&live)]);
    grainlogic(&["evaluate", "--scene", "and-stiffness", "--genome", g, "--modes", "--record", mcap.to_str().unwrap()]);
    grainlogic(&["replay", mcap.to_str().unwrap(), "--rerun", &save(&replay)]);
    for f in [&live, &replay] {
        let out = Command::new(&rerun).args(["rrd", "verify"]).arg(f).output().unwrap();
        assert!(
            out.status.success(),
            "rerun rrd verify {}: {}{}",
            f.display(),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let out = Command::new(&rerun).args(["rrd", "print", "--verbose"]).arg(&live).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    // Each entity with the parts drawn in it (an entity may hold several:
    // a box with its legend, the disks with their phase arrows).
    for (entity, component) in [
        ("/case/11/packing/disks", "Points2D:positions"),
        ("/case/10/packing/ports", "Points2D:labels"),
        ("/case/11/packing/frame", "LineStrips2D:strips"),
        ("/case/11/packing/frame", "Points2D:labels"),
        ("/case/01/signals", "Scalars:scalars"),
        ("/case/11/spectrum/axes", "LineStrips2D:strips"),
        ("/case/11/spectrum/axes", "Points2D:labels"),
        ("/case/11/spectrum/output", "LineStrips2D:strips"),
        ("/case/10/response/frame", "LineStrips2D:radii"),
        ("/case/10/response/frame", "Points2D:labels"),
        ("/case/11/response/disks", "Points2D:colors"),
        ("/case/11/response/disks", "Arrows2D:vectors"),
        ("/modes/frequencies/modes", "Points2D:positions"),
        ("/modes/frequencies/band_gap", "LineStrips2D:strips"),
        ("/modes/shape/near_drive/disks", "Arrows2D:vectors"),
        ("/modes/shape/near_drive/title", "Points2D:labels"),
        ("/evaluation", "TextDocument:text"),
    ] {
        assert!(rows(&text, entity, component) > 0, "{entity} with {component} missing from the .rrd");
    }
    for f in [&live, &replay] {
        let labels: Vec<String> = ["11", "10", "01"].iter().map(|s| s.to_string()).collect();
        check_blueprint(&rerun, f, &grainlogic::viewer::layout::evaluation(&labels, true));
    }
    // Frames are drawn about 30 times per drive period: every k-th of the 10^4 steps.
    let json = grainlogic(&["evaluate", "--scene", "and-stiffness", "--genome", g, "--format", "json"]);
    let e: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    let (dt, omega) = (e["dt"].as_f64().unwrap(), e["omega"].as_f64().unwrap());
    let k = grainlogic::viewer::frame_every(dt, omega, 1);
    let per_period = 2.0 * std::f64::consts::PI / omega / (k as f64 * dt);
    assert!((30.0..33.0).contains(&per_period), "{per_period} frames per period");
    let frames = (0..10_000u64).filter(|s| s % k == 0).count();
    for case in ["11", "10", "01"] {
        for (entity, component) in [
            ("packing/disks", "Points2D:positions"),
            ("packing/ports", "Points2D:positions"),
            ("signals", "Scalars:scalars"),
        ] {
            let path = format!("/case/{case}/{entity}");
            assert_eq!(rows(&text, &path, component), frames, "{path}");
        }
    }
    // Every step on request.
    let all = d.join("all.rrd");
    grainlogic(&["evaluate", "--scene", "and-stiffness", "--genome", g, "--rerun", &save(&all), "--rerun-every", "1"]);
    let out = Command::new(&rerun).args(["rrd", "print", "--verbose"]).arg(&all).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(rows(&text, "/case/10/packing/disks", "Points2D:positions"), 10_000);
    assert_eq!(rows(&text, "/case/10/signals", "Scalars:scalars"), 10_000);
    // The live run logs its frames while it simulates, the replay after
    // reading them: the same data, in another order.
    same_data(&rerun, &live, &replay);
}

#[test]
fn evolve_logs_generations_to_an_rrd_file() {
    let Some(rerun) = rerun_cli() else { return };
    let d = Scratch::new("viewer-evolve");
    let rrd = d.join("evolve.rrd");
    let out_dir = d.join("ev");
    grainlogic(&[
        "evolve",
        "--scene",
        "xor-mass",
        "--population",
        "6",
        "--generations",
        "5",
        "--replicates",
        "1",
        "--out",
        out_dir.to_str().unwrap(),
        "--rerun",
        &format!("save:{}", rrd.display()),
    ]);
    let out = Command::new(&rerun).args(["rrd", "verify"]).arg(&rrd).output().unwrap();
    assert!(out.status.success());
    let out = Command::new(&rerun).args(["rrd", "print", "--verbose"]).arg(&rrd).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    for e in [
        "/evolve/replicate_0/fitness/best",
        "/evolve/replicate_0/fitness/mean",
        "/evolve/replicate_0/best_design/disks",
        "/evolve/replicate_0/best_gains/G11",
        "/evolve/replicate_0/age_fitness/front",
        "/evolve/replicate_0/age_fitness/axes",
    ] {
        assert!(text.contains(&format!(" - {e} - ")), "{e} missing");
    }
    check_blueprint(&rerun, &rrd, &grainlogic::viewer::layout::evolution(1));
}

#[test]
fn bad_rerun_targets_fail_clearly() {
    let out =
        Command::new(env!("CARGO_BIN_EXE_grainlogic")).args(["evaluate", "--rerun", "sideways"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("sideways") && err.contains("save:FILE.rrd"), "{err}");
}

#[test]
fn bad_magnifications_fail_clearly() {
    for m in ["0", "-3", "NaN", "inf", "1e9", "five"] {
        for cmd in [&["evaluate", "--rerun", "save:x.rrd"][..], &["replay", "none.mcap", "--rerun", "save:x.rrd"]] {
            let out =
                Command::new(env!("CARGO_BIN_EXE_grainlogic")).args(cmd).args(["--rerun-magnify", m]).output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{cmd:?} --rerun-magnify {m}: {err}");
            assert!(err.contains("--rerun-magnify"), "{cmd:?} --rerun-magnify {m}: {err}");
            assert!(err.contains("from 1 to 1000") || err.contains(&format!("'{m}'")), "{m}: {err}");
            assert!(!std::path::Path::new("x.rrd").exists());
        }
    }
}

#[test]
fn every_output_is_a_series_of_the_signals_live_and_replayed() {
    let Some(rerun) = rerun_cli() else { return };
    let d = Scratch::new("viewer-two-outputs");
    let scene = d.join("two.toml");
    let s = grainlogic::Scene::load("and-mass").unwrap().scene;
    let text = s.to_toml().replace("output = 27", "output = [27, 25]");
    assert!(text.contains("output = [27, 25]"));
    std::fs::write(&scene, text).unwrap();
    let (live, mcap, replay) = (d.join("live.rrd"), d.join("run.mcap"), d.join("replay.rrd"));
    let save = |p: &PathBuf| format!("save:{}", p.display());
    let sc = scene.to_str().unwrap();
    grainlogic(&["evaluate", "--scene", sc, "--rerun", &save(&live)]);
    grainlogic(&["evaluate", "--scene", sc, "--record", mcap.to_str().unwrap()]);
    grainlogic(&["replay", mcap.to_str().unwrap(), "--rerun", &save(&replay)]);
    for f in [&live, &replay] {
        let out = Command::new(&rerun).args(["rrd", "print", "-vvv"]).arg(f).output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("[input A (2), input B (4), output (27), output (25)]"), "{}: series names", f.display());
        // Each output's spectrum, the further one's beside the first's.
        for entity in ["/case/11/spectrum/output", "/case/11/spectrum/output_25"] {
            assert!(text.contains(&format!(" - {entity} - ")), "{}: {entity}", f.display());
        }
    }
    same_data(&rerun, &live, &replay);
}

/// A steady evaluation is drawn as its cases' first stretches (a period of
/// a periodic orbit, an aperiodic case's last periods), replayed in a run
/// per length: live, every case is drawn over its whole stretch, and a
/// replay of its recording logs the same data.
#[test]
fn a_steady_evaluation_is_drawn_live_as_its_recording_replays() {
    let Some(rerun) = rerun_cli() else { return };
    let d = Scratch::new("viewer-steady");
    let (live, mcap, replay) = (d.join("live.rrd"), d.join("run.mcap"), d.join("replay.rrd"));
    let save = |p: &PathBuf| format!("save:{}", p.display());
    // A design with periodic and aperiodic cases: stretches of two lengths.
    let g = "010101111111000110101110111110";
    let json = grainlogic(&["evaluate", "--scene", "and-mass-steady", "--genome", g, "--format", "json"]);
    let e: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    let statuses: Vec<&str> = ["11", "10", "01"].iter().map(|c| e["steady"][c]["status"].as_str().unwrap()).collect();
    assert!(statuses.contains(&"periodic") && statuses.contains(&"aperiodic"), "{statuses:?}");
    grainlogic(&["evaluate", "--scene", "and-mass-steady", "--genome", g, "--rerun", &save(&live)]);
    grainlogic(&["evaluate", "--scene", "and-mass-steady", "--genome", g, "--record", mcap.to_str().unwrap()]);
    grainlogic(&["replay", mcap.to_str().unwrap(), "--rerun", &save(&replay)]);
    let out = Command::new(&rerun).args(["rrd", "print", "--verbose"]).arg(&live).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let (dt, omega, n) = (e["dt"].as_f64().unwrap(), e["omega"].as_f64().unwrap(), e["steps"].as_u64().unwrap());
    let k = grainlogic::viewer::frame_every(dt, omega, 1);
    for (case, status) in ["11", "10", "01"].iter().zip(&statuses) {
        let periods = if *status == "aperiodic" { grainlogic::evaluate::steady::SPREAD_PERIODS as u64 } else { 1 };
        let frames = (periods * n).div_ceil(k) as usize;
        for (entity, component) in [("packing/disks", "Points2D:positions"), ("signals", "Scalars:scalars")] {
            let path = format!("/case/{case}/{entity}");
            assert_eq!(rows(&text, &path, component), frames, "{path} ({status})");
        }
    }
    same_data(&rerun, &live, &replay);
}
