//! Work split into tasks (`--shard I/N`, `--replicate R`, `--task K`) and
//! merged (`grainlogic merge`) equals the same run in one process; a task
//! missing, half-written or of another run is named. The Slurm scripts
//! `grainlogic slurm --dry-run` writes. (The runs on a real Slurm cluster
//! are in tests/slurm.rs.)

mod common;

use common::{assert_same_run, grainlogic_fails, grainlogic_ok, Scratch};

#[test]
fn a_random_search_in_shards_merges_into_the_whole_search() {
    let dir = Scratch::new("cluster-random");
    let (one, split) = (dir.join("one"), dir.join("split"));
    let base = ["random-search", "--scene", "and-stiffness", "--samples", "30", "--seed", "5"];
    grainlogic_ok(&[&base[..], &["--out", one.to_str().unwrap()]].concat());
    let out = split.to_str().unwrap();
    // Shards in any order, of unequal size (30 = 7 + 8 + 7 + 8).
    for i in [3, 0, 2] {
        grainlogic_ok(&[&base[..], &["--out", out, "--shard", &format!("{i}/4")]].concat());
    }
    let err = grainlogic_fails(&["merge", out]);
    assert!(err.contains("shards/1/shard.json: missing: shard 1 of 4 has not finished"), "{err}");
    grainlogic_ok(&[&base[..], &["--out", out, "--shard", "1/4"]].concat());
    // A shard's samples changed after it finished: named.
    let s2 = split.join("shards/2/samples.jsonl");
    let good = std::fs::read(&s2).unwrap();
    std::fs::write(&s2, [&good[..], b"\n"].concat()).unwrap();
    let err = grainlogic_fails(&["merge", out]);
    assert!(err.contains("shards/2/samples.jsonl: not the data") && err.contains("run shard 2 again"), "{err}");
    std::fs::write(&s2, &good).unwrap();
    // A shard of another split beside them: named, not merged in.
    std::fs::create_dir_all(split.join("shards/7")).unwrap();
    let err = grainlogic_fails(&["merge", out]);
    assert!(err.contains("shards/7: a shard of another split (the run has 4 shards"), "{err}");
    std::fs::remove_dir_all(split.join("shards/7")).unwrap();
    // A shard.json whose counts are absurd: an error, not an allocation.
    let s0 = split.join("shards/0/shard.json");
    let good0 = std::fs::read_to_string(&s0).unwrap();
    std::fs::write(&s0, good0.replace("\"total\": 30", "\"total\": 1000000000000000000")).unwrap();
    let err = grainlogic_fails(&["merge", out]);
    assert!(err.contains("shards/0/shard.json: shards 4, items 0..7 of 1000000000000000000"), "{err}");
    std::fs::write(&s0, good0).unwrap();
    let text = grainlogic_ok(&["merge", out]);
    assert!(text.contains("and-ness  mean"), "{text}");
    assert_same_run(&one, &split, &["shards"]);
    // The summary's statistics are over all 30 samples.
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(split.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["stats"]["count"], 30);
}

#[test]
fn shards_of_different_runs_are_not_merged() {
    let dir = Scratch::new("cluster-mixed");
    let out = dir.join("mixed");
    let out = out.to_str().unwrap();
    let base = ["random-search", "--scene", "and-stiffness", "--samples", "8", "--out", out];
    grainlogic_ok(&[&base[..], &["--seed", "1", "--shard", "0/2"]].concat());
    grainlogic_ok(&[&base[..], &["--seed", "2", "--shard", "1/2"]].concat());
    let err = grainlogic_fails(&["merge", out]);
    assert!(err.contains("shards/1/shard.json: of another run") && err.contains("seed 2"), "{err}");
    // Bad splits are refused at the flag.
    for bad in ["2/2", "0/0", "1", "-1/3", "a/b"] {
        let err = grainlogic_fails(&[&base[..], &["--shard", bad]].concat());
        assert!(err.contains("is not a shard I/N"), "{bad}: {err}");
    }
}

#[test]
fn an_evolution_run_as_replicate_tasks_merges_into_the_whole_run() {
    let dir = Scratch::new("cluster-evolve");
    let (one, split) = (dir.join("one"), dir.join("split"));
    let base = [
        "evolve",
        "--scene",
        "and-stiffness",
        "--population",
        "6",
        "--generations",
        "5",
        "--replicates",
        "3",
        "--seed",
        "4",
    ];
    grainlogic_ok(&[&base[..], &["--out", one.to_str().unwrap(), "--record", "best"]].concat());
    let out = split.to_str().unwrap();
    let task = |r: &str, extra: &[&str]| {
        grainlogic_ok(&[&base[..], &["--out", out, "--record", "best", "--replicate", r], extra].concat())
    };
    task("2", &[]);
    // Replicate 0 stopped part-way, as a killed task leaves it.
    task("0", &["--stop-after", "2"]);
    let err = grainlogic_fails(&["merge", out]);
    assert!(
        err.contains("replicate-0/result.json: missing")
            && err.contains("has not finished: run it again with --resume"),
        "{err}"
    );
    task("0", &["--resume"]);
    let err = grainlogic_fails(&["merge", out]);
    assert!(
        err.contains("replicate-1/result.json: missing: replicate 1 of 3") && err.contains("it has not run"),
        "{err}"
    );
    task("1", &[]);
    let text = grainlogic_ok(&["merge", out]);
    assert!(text.contains("summary.json"), "{text}");
    assert_same_run(&one, &split, &[]);
    // `report` accepts the merged run as it does the whole one.
    grainlogic_ok(&["report", out]);
    // A replicate out of range is refused.
    let err = grainlogic_fails(&[&base[..], &["--out", out, "--replicate", "3"]].concat());
    assert!(err.contains("--replicate 3: the run has 3 replicates (0 to 2)"), "{err}");
}

#[test]
fn a_replicate_of_another_run_is_not_merged() {
    let dir = Scratch::new("cluster-evolve-mixed");
    let out = dir.join("mixed");
    let out = out.to_str().unwrap();
    let base = [
        "evolve",
        "--scene",
        "and-stiffness",
        "--population",
        "4",
        "--generations",
        "2",
        "--replicates",
        "2",
        "--out",
        out,
    ];
    grainlogic_ok(&[&base[..], &["--seed", "1", "--replicate", "0"]].concat());
    grainlogic_ok(&[&base[..], &["--seed", "9", "--replicate", "1"]].concat());
    let err = grainlogic_fails(&["merge", out]);
    assert!(err.contains("replicate-1/result.json: of another run") && err.contains("seed 9"), "{err}");
}

#[test]
fn the_paper_run_as_tasks_merges_into_the_whole_run() {
    let dir = Scratch::new("cluster-paper");
    let (one, split) = (dir.join("one"), dir.join("split"));
    grainlogic_ok(&["paper", "--quick", "--out", one.to_str().unwrap()]);
    let out = split.to_str().unwrap();
    let tasks = grainlogic::studies::paper::tasks().unwrap().len();
    assert_eq!(tasks, 20, "five experiments of a random search and three replicates");
    for k in (0..tasks).rev() {
        if k != 6 {
            grainlogic_ok(&["paper", "--quick", "--out", out, "--task", &k.to_string()]);
        }
    }
    let err = grainlogic_fails(&["merge", out]);
    assert!(err.contains("and-mass/evolve/replicate-1/result.json: missing"), "{err}");
    grainlogic_ok(&["paper", "--quick", "--out", out, "--task", "6"]);
    let text = grainlogic_ok(&["merge", out]);
    assert!(text.contains("results.md"), "{text}");
    assert_same_run(&one, &split, &[]);
    // Each AND/XOR experiment's evolved best, re-scored in steady state, is
    // what `evaluate` gives for it under the -steady preset.
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("results.json")).unwrap()).unwrap();
    let md = std::fs::read_to_string(one.join("results.md")).unwrap();
    let mut rescored = 0;
    for r in results.as_array().unwrap() {
        let preset = r["experiment"]["preset"].as_str().unwrap();
        let st = &r["steady"];
        if preset.starts_with("bandgap") {
            assert!(st.is_null(), "{preset} has no steady preset: {st}");
            continue;
        }
        let genome = r["evolved"]["best"]["genome"].as_str().unwrap();
        assert_eq!(st["genome"], genome);
        assert_eq!(st["preset"], format!("{preset}-steady"));
        let e: serde_json::Value = serde_json::from_str(&grainlogic_ok(&[
            "evaluate",
            "--scene",
            &format!("{preset}-steady"),
            "--genome",
            genome,
            "--format",
            "json",
        ]))
        .unwrap();
        assert_eq!(st["fitness"], e["fitness"]["value"], "{preset}");
        assert!(md.contains(&format!("{:.3} (`{preset}-steady`)", st["fitness"].as_f64().unwrap())), "{md}");
        rescored += 1;
    }
    assert_eq!(rescored, 4);
    // A part of another paper run in the same folder is refused.
    let err = grainlogic_fails(&["paper", "--quick", "--seed", "2", "--out", out, "--task", "0"]);
    assert!(err.contains("paper.json: a paper run with quick = true, seed 1 is in this folder"), "{err}");
}

#[test]
fn the_accuracy_study_in_shards_merges_into_the_whole_study() {
    let dir = Scratch::new("cluster-accuracy");
    let (one, split) = (dir.join("one"), dir.join("split"));
    let base = ["bench", "accuracy", "--scene", "and-stiffness", "--genomes", "2", "--format", "json"];
    grainlogic_ok(&[&base[..], &["--out", one.to_str().unwrap()]].concat());
    let out = split.to_str().unwrap();
    for i in 0..3 {
        grainlogic_ok(&[&base[..], &["--out", out, "--shard", &format!("{i}/3")]].concat());
    }
    grainlogic_ok(&["merge", out]);
    // The report's figures, its timings aside (the CSV, the table and the
    // plot show the cost per evaluation, which differs between runs).
    let one_dir = Scratch::new("cluster-accuracy-json-one");
    let split_dir = Scratch::new("cluster-accuracy-json-split");
    std::fs::copy(one.join("accuracy.json"), one_dir.join("accuracy.json")).unwrap();
    std::fs::copy(split.join("accuracy.json"), split_dir.join("accuracy.json")).unwrap();
    assert_same_run(&one_dir, &split_dir, &[]);
    for f in ["accuracy.csv", "accuracy.txt", "accuracy.svg", "accuracy.png"] {
        assert!(split.join(f).is_file(), "{f}");
    }
}

fn script(dir: &std::path::Path, name: &str) -> String {
    std::fs::read_to_string(dir.join("slurm").join(name)).unwrap()
}

#[test]
fn slurm_scripts_run_each_task_and_resubmit_only_what_is_unfinished() {
    let dir = Scratch::new("cluster-slurm-dry");
    let out = dir.join("rs");
    let o = out.to_str().unwrap();
    let run = ["slurm", "random-search", "--scene", "and-stiffness", "--samples", "12", "--shards", "3", "--out", o];
    let opts = [
        "--dry-run",
        "--partition",
        "short",
        "--time",
        "00:10:00",
        "--array-max",
        "2",
        "--cpus-per-task",
        "2",
        "--sbatch-arg=--mem=1G",
    ];
    let said = grainlogic_ok(&[&run[..], &opts[..]].concat());
    assert!(said.contains("3 tasks, 0 done (none), 3 to run (0-2)"), "{said}");
    let tasks = script(&out, "tasks.sbatch");
    for line in [
        "#SBATCH --array=0-2%2",
        "#SBATCH --cpus-per-task=2",
        "#SBATCH --partition=short",
        "#SBATCH --time=00:10:00",
        "#SBATCH --mem=1G",
        "export RAYON_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"",
        "random-search --scene and-stiffness --samples 12 --seed 1 --out",
        "--shard \"$SLURM_ARRAY_TASK_ID\"/3",
    ] {
        assert!(tasks.contains(line), "{line:?} not in\n{tasks}");
    }
    let merge = script(&out, "merge.sbatch");
    assert!(merge.contains(&format!(" merge {o}\n")), "{merge}");
    assert!(said.contains("--dependency=afterok:ARRAY_JOB --kill-on-invalid-dep=yes"), "{said}");
    // The scripts' tasks, run by hand as Slurm would, then the same
    // command again: only the missing shard is to run.
    for i in [0, 2] {
        grainlogic_ok(&[
            "random-search",
            "--scene",
            "and-stiffness",
            "--samples",
            "12",
            "--out",
            o,
            "--shard",
            &format!("{i}/3"),
        ]);
    }
    let said = grainlogic_ok(&[&run[..], &opts[..]].concat());
    assert!(said.contains("3 tasks, 2 done (0,2), 1 to run (1)"), "{said}");
    assert!(script(&out, "tasks.sbatch").contains("#SBATCH --array=1%2\n"));
    // An evolution: one task per replicate, each resuming its checkpoint.
    let ev = dir.join("ev");
    grainlogic_ok(&[
        "slurm",
        "evolve",
        "--scene",
        "and-mass",
        "--replicates",
        "4",
        "--out",
        ev.to_str().unwrap(),
        "--dry-run",
    ]);
    let tasks = script(&ev, "tasks.sbatch");
    assert!(
        tasks.contains("#SBATCH --array=0-3\n") && tasks.contains("--replicate \"$SLURM_ARRAY_TASK_ID\" --resume"),
        "{tasks}"
    );
    // The paper: its 20 parts.
    let pp = dir.join("paper");
    grainlogic_ok(&["slurm", "paper", "--quick", "--out", pp.to_str().unwrap(), "--dry-run"]);
    let tasks = script(&pp, "tasks.sbatch");
    assert!(
        tasks.contains("#SBATCH --array=0-19\n") && tasks.contains("--quick --task \"$SLURM_ARRAY_TASK_ID\" --resume"),
        "{tasks}"
    );
    // A folder whose path Slurm's #SBATCH lines cannot hold is refused.
    let spaced = dir.join("with space");
    let err =
        grainlogic_fails(&["slurm", "random-search", "--shards", "2", "--out", spaced.to_str().unwrap(), "--dry-run"]);
    assert!(err.contains("cannot hold a path with spaces"), "{err}");
    // A value that would break the script is refused.
    let err = grainlogic_fails(&[&run[..], &["--dry-run", "--partition", "a\nb"]].concat());
    assert!(err.contains("--partition \"a\\nb\": not a value for an #SBATCH line"), "{err}");
}

#[test]
fn without_slurm_a_submission_says_what_is_missing() {
    let dir = Scratch::new("cluster-no-slurm");
    let out = dir.join("rs");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_grainlogic"))
        .args(["slurm", "random-search", "--samples", "4", "--shards", "2", "--out", out.to_str().unwrap()])
        .env("PATH", "")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("\"sbatch\"") && err.contains("is Slurm installed here"), "{err}");
    assert!(!out.join("slurm/jobs.json").exists(), "nothing was submitted");
}
