//! `grainlogic slurm` on a real Slurm cluster: runs submitted as array jobs
//! and merged by the dependent job equal the same runs on one machine; a
//! task cancelled mid-run is resubmitted alone and resumes from its
//! checkpoint; a failing task cancels the merge and is reported.
//!
//! `.ci/run` starts a one-node cluster (`tools/slurm-local.sh start`) and
//! sets GRAINLOGIC_SLURM=1, which makes a missing cluster a failure. Without
//! it and without a cluster, these tests say so and pass without running.

mod common;

use common::{assert_same_run, grainlogic_ok, Scratch};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// Whether a Slurm cluster answers here.
fn cluster() -> bool {
    let up = Command::new("sinfo")
        .args(["-h", "-o", "%t"])
        .output()
        .map(|o| o.status.success() && !o.stdout.is_empty())
        .unwrap_or(false);
    if !up {
        assert!(
            std::env::var_os("GRAINLOGIC_SLURM").is_none(),
            "GRAINLOGIC_SLURM is set, but no Slurm cluster answers `sinfo` (SLURM_CONF={:?})",
            std::env::var_os("SLURM_CONF")
        );
        eprintln!("skipped: no Slurm cluster here (tools/slurm-local.sh start makes one)");
    }
    up
}

fn slurm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_grainlogic")).arg("slurm").args(args).output().expect("the binary runs")
}

fn text(o: &std::process::Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// The job ids of the run's last submission.
fn jobs(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("slurm/jobs.json")).unwrap()).unwrap()
}

/// Wait (at most `limit`) until `done` holds.
fn wait_for(limit: Duration, what: &str, mut done: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !done() {
        assert!(t0.elapsed() < limit, "waited {limit:?} for {what}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn queued(ids: &[&str]) -> bool {
    let o = Command::new("squeue").args(["-h", "-o", "%i", "--jobs", &ids.join(",")]).output().unwrap();
    !String::from_utf8_lossy(&o.stdout).trim().is_empty()
}

#[test]
fn a_random_search_and_an_evolution_on_the_cluster_equal_the_runs_on_one_machine() {
    if !cluster() {
        return;
    }
    let dir = Scratch::new("slurm-equal");
    let (one, cl) = (dir.join("random-one"), dir.join("random-cluster"));
    let rs = ["--scene", "and-stiffness", "--samples", "24", "--seed", "3"];
    grainlogic_ok(&[&["random-search"][..], &rs, &["--out", one.to_str().unwrap()]].concat());
    let o = slurm(&[&["random-search"][..], &rs, &["--shards", "4", "--out", cl.to_str().unwrap(), "--wait"]].concat());
    let said = text(&o);
    assert!(o.status.success(), "{said}");
    assert!(said.contains("4 tasks, 0 done (none), 4 to run (0-3)") && said.contains("merged after"), "{said}");
    assert_same_run(&one, &cl, &["shards", "slurm"]);
    for i in 0..4 {
        assert!(cl.join(format!("slurm/logs/task-{i}.log")).is_file(), "task {i}'s log");
    }
    // The same command again: nothing left to do.
    let o = slurm(&[&["random-search"][..], &rs, &["--shards", "4", "--out", cl.to_str().unwrap(), "--wait"]].concat());
    assert!(o.status.success() && text(&o).contains("already merged: nothing to submit"), "{}", text(&o));

    let (one, cl) = (dir.join("evolve-one"), dir.join("evolve-cluster"));
    let ev =
        ["--scene", "and-stiffness", "--population", "6", "--generations", "5", "--replicates", "3", "--seed", "2"];
    grainlogic_ok(&[&["evolve"][..], &ev, &["--out", one.to_str().unwrap()]].concat());
    let o = slurm(&[&["evolve"][..], &ev, &["--out", cl.to_str().unwrap(), "--wait"]].concat());
    assert!(o.status.success(), "{}", text(&o));
    assert_same_run(&one, &cl, &["slurm"]);
}

#[test]
fn a_task_cancelled_mid_run_is_resubmitted_alone_and_resumes_from_its_checkpoint() {
    if !cluster() {
        return;
    }
    let dir = Scratch::new("slurm-cancel");
    let (one, cl) = (dir.join("one"), dir.join("cluster"));
    let ev =
        ["--scene", "and-stiffness", "--population", "8", "--generations", "60", "--replicates", "3", "--seed", "6"];
    let run = [&["evolve"][..], &ev, &["--out", cl.to_str().unwrap()]].concat();
    let o = slurm(&run);
    assert!(o.status.success(), "{}", text(&o));
    let j = jobs(&cl);
    let (array, merge) = (j["array"].as_str().unwrap().to_string(), j["merge"].as_str().unwrap().to_string());
    // While they run, the same command submits nothing twice.
    let o = slurm(&run);
    assert!(
        !o.status.success() && text(&o).contains("the earlier submission is still queued or running"),
        "{}",
        text(&o)
    );
    assert_eq!(jobs(&cl), j, "the job ids of the running submission are kept");
    // Cancel replicate 1 once it has checkpointed a few generations.
    let log = cl.join("replicate-1/log.jsonl");
    wait_for(Duration::from_secs(300), "replicate 1 to checkpoint 3 generations", || {
        std::fs::read_to_string(&log).map(|t| t.lines().count() >= 3).unwrap_or(false)
    });
    let st = Command::new("scancel").arg(format!("{array}_1")).status().unwrap();
    assert!(st.success());
    wait_for(Duration::from_secs(300), "the jobs to leave the queue", || !queued(&[&array, &merge]));
    assert!(!cl.join("summary.json").exists(), "the merge must not run after a cancelled task");
    assert!(!cl.join("replicate-1/result.json").exists(), "replicate 1 was cancelled before it finished");
    let had = std::fs::read_to_string(&log).unwrap().lines().count();
    assert!(had < 60, "replicate 1 ran {had} generations before its cancel took");
    // The same command again: only task 1 runs, from its checkpoint.
    grainlogic_ok(&[&["evolve"][..], &ev, &["--out", one.to_str().unwrap()]].concat());
    let o = slurm(&[&run[..], &["--wait"]].concat());
    let said = text(&o);
    assert!(o.status.success(), "{said}");
    assert!(said.contains("3 tasks, 2 done (0,2), 1 to run (1)") && said.contains("tasks 1)"), "{said}");
    let task_log = std::fs::read_to_string(cl.join("slurm/logs/task-1.log")).unwrap();
    assert!(!task_log.contains("starting over"), "the resubmitted task resumes, it does not start over:\n{task_log}");
    assert_same_run(&one, &cl, &["slurm"]);
}

#[test]
fn a_failing_task_cancels_the_merge_and_the_command_says_which() {
    if !cluster() {
        return;
    }
    let dir = Scratch::new("slurm-fail");
    let cl = dir.join("cluster");
    // Replicate 2's folder holds results without a checkpoint: its task
    // (which resumes) refuses to run over them.
    std::fs::create_dir_all(cl.join("replicate-2")).unwrap();
    std::fs::write(cl.join("replicate-2/evaluations.jsonl"), "{}\n").unwrap();
    let ev = ["--scene", "and-stiffness", "--population", "4", "--generations", "3", "--replicates", "3"];
    let o = slurm(&[&["evolve"][..], &ev, &["--out", cl.to_str().unwrap(), "--wait"]].concat());
    let said = text(&o);
    assert!(!o.status.success(), "{said}");
    assert!(said.contains("did not merge: merge job") && said.contains("CANCELLED"), "{said}");
    assert!(
        said.contains("task 2 did not finish") && said.contains("checkpoint.json: missing, beside the results"),
        "{said}"
    );
    assert!(!said.contains("task 0 did not finish") && !said.contains("task 1 did not finish"), "{said}");
    assert!(!cl.join("summary.json").exists());
    // Fixed, the same command completes what is missing.
    std::fs::remove_dir_all(cl.join("replicate-2")).unwrap();
    let o = slurm(&[&["evolve"][..], &ev, &["--out", cl.to_str().unwrap(), "--wait"]].concat());
    let said = text(&o);
    assert!(o.status.success() && said.contains("1 to run (2)"), "{said}");
    assert!(cl.join("summary.json").is_file());
}
