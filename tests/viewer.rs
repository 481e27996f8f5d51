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
    for entity in [
        "/case/11/disks",
        "/case/10/ports",
        "/case/01/signals",
        "/case/11/spectrum/output",
        "/case/11/spectrum/drive_frequency",
        "/case/11/walls",
        "/case/11/periodic_box",
        "/packing/relaxed",
        "/modes/eigenfrequencies",
        "/modes/band_gap",
        "/evaluation",
    ] {
        assert!(text.contains(entity), "{entity} missing from the .rrd");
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
        for (entity, component) in
            [("disks", "Points2D:positions"), ("ports", "Points2D:positions"), ("signals", "Scalars:scalars")]
        {
            let path = format!("/case/{case}/{entity}");
            assert_eq!(rows(&text, &path, component), frames, "{path}");
        }
    }
    // Every step on request.
    let all = d.join("all.rrd");
    grainlogic(&["evaluate", "--scene", "and-stiffness", "--genome", g, "--rerun", &save(&all), "--rerun-every", "1"]);
    let out = Command::new(&rerun).args(["rrd", "print", "--verbose"]).arg(&all).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(rows(&text, "/case/10/disks", "Points2D:positions"), 10_000);
    assert_eq!(rows(&text, "/case/10/signals", "Scalars:scalars"), 10_000);
    // The live run logs its frames while it simulates, the replay after
    // reading them: the same data, in another order.
    let out = Command::new(&rerun).args(["rrd", "compare", "--unordered"]).arg(&live).arg(&replay).output().unwrap();
    assert!(
        out.status.success(),
        "live and replay differ: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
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
        "/evolve/replicate_0/best_design",
        "/evolve/replicate_0/age_fitness",
    ] {
        assert!(text.contains(e), "{e} missing");
    }
}

#[test]
fn bad_rerun_targets_fail_clearly() {
    let out =
        Command::new(env!("CARGO_BIN_EXE_grainlogic")).args(["evaluate", "--rerun", "sideways"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("sideways") && err.contains("save:FILE.rrd"), "{err}");
}
