//! AFPO, NSGA-II and random search: the algorithms' rules, determinism,
//! threads, and resumption after a kill.

mod common;

use common::Scratch;
use grainlogic::scene::genome::Genome;
use grainlogic::search::{dominates, Afpo, Algorithm, Member};
use grainlogic::Scene;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::process::Command;

fn m(fitness: f64, age: u32, id: u64) -> Member {
    Member { genome: "0".repeat(30), age, id, fitness, objectives: Vec::new() }
}

#[test]
fn pareto_domination_on_fitness_and_age() {
    assert!(dominates(&m(2.0, 1, 0), &m(1.0, 1, 1)), "fitter, same age");
    assert!(dominates(&m(1.0, 0, 0), &m(1.0, 3, 1)), "younger, same fitness");
    assert!(dominates(&m(2.0, 0, 0), &m(1.0, 3, 1)), "fitter and younger");
    assert!(!dominates(&m(2.0, 3, 0), &m(1.0, 0, 1)), "fitter but older: a trade-off");
    assert!(!dominates(&m(1.0, 0, 0), &m(2.0, 3, 1)), "younger but less fit: a trade-off");
    assert!(!dominates(&m(1.0, 2, 0), &m(2.0, 1, 1)));
    assert!(dominates(&m(1.0, 1, 5), &m(1.0, 1, 4)) && !dominates(&m(1.0, 1, 4), &m(1.0, 1, 5)), "ties: newer wins");
}

fn afpo(population: usize) -> Afpo {
    Afpo { population, mutation_rate: 0.05 }
}

#[test]
fn expansion_ages_members_keeps_parent_ages_and_injects_a_newcomer() {
    let scene = Scene::load("and-mass").unwrap().scene;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let a = afpo(8);
    let mut next = 0;
    let mut pop = a.initial(&scene, &mut rng, &mut next);
    assert_eq!(pop.len(), 8);
    assert!(pop.iter().all(|m| m.age == 0));
    for (k, p) in pop.iter_mut().enumerate() {
        p.age = k as u32 * 3;
        p.fitness = k as f64;
    }
    let cand = a.expand(&scene, &pop, &mut rng, &mut next);
    assert_eq!(cand.len(), 2 * 8 - 1, "P members and P-1 offspring");
    for (old, new) in pop.iter().zip(&cand) {
        assert_eq!(new.age, old.age + 1, "every member is one generation older");
        assert_eq!(new.genome, old.genome);
    }
    let parent_ages: Vec<u32> = pop.iter().map(|p| p.age + 1).collect();
    for child in &cand[8..cand.len() - 1] {
        assert!(parent_ages.contains(&child.age), "an offspring keeps its parent's age (then ages): {}", child.age);
        assert!(child.fitness.is_nan(), "offspring are unevaluated");
    }
    let newcomer = cand.last().unwrap();
    assert_eq!(newcomer.age, 0, "the injected genome is new");
    let ids: std::collections::HashSet<u64> = cand.iter().map(|c| c.id).collect();
    assert_eq!(ids.len(), cand.len(), "ids are unique");
}

#[test]
fn contraction_returns_p_members_and_never_removes_the_front() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let a = afpo(5);
    // (fitness, age): the best-for-its-age members form the front.
    let cand: Vec<Member> = (0..9).map(|k| m((k % 5) as f64 + 0.1 * k as f64, (k / 2) as u32, k as u64)).collect();
    let front: Vec<u64> = cand.iter().filter(|c| !cand.iter().any(|o| dominates(o, c))).map(|c| c.id).collect();
    let out = a.contract(cand, &mut rng);
    assert_eq!(out.len(), 5);
    for id in front {
        assert!(out.iter().any(|o| o.id == id), "a non-dominated member ({id}) was removed");
    }
}

#[test]
fn band_gap_mutation_preserves_the_number_of_light_particles() {
    let scene = Scene::load("bandgap-mass").unwrap().scene;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let a = Afpo { population: 30, mutation_rate: 0.3 };
    let mut g = Genome::random(&scene, &mut rng);
    let mut changed = 0;
    for _ in 0..500 {
        let h = a.mutate(&scene, &g, &mut rng);
        assert_eq!(h.zeros(), 9);
        changed += usize::from(h != g);
        g = h;
    }
    assert!(changed > 400, "mutations do move light particles ({changed} of 500 changed)");
    // The ordinary mutation flips bits at the given rate.
    let gates = Scene::load("and-mass").unwrap().scene;
    let a = Afpo { population: 50, mutation_rate: 0.05 };
    let g = Genome::random(&gates, &mut rng);
    let flips: usize = (0..2000)
        .map(|_| a.mutate(&gates, &g, &mut rng).bits.iter().zip(&g.bits).filter(|(x, y)| x != y).count())
        .sum();
    let rate = flips as f64 / (2000.0 * 30.0);
    assert!((rate - 0.05).abs() < 0.005, "flip rate {rate}");
}

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_grainlogic")
}

fn evolve_args(out: &Path) -> Vec<String> {
    [
        "evolve",
        "--scene",
        "xor-mass",
        "--population",
        "10",
        "--generations",
        "40",
        "--replicates",
        "2",
        "--seed",
        "5",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([out.display().to_string()])
    .collect()
}

/// What must agree between runs: every generation's log and the final populations.
fn outcome(out: &Path) -> Vec<String> {
    let mut v = Vec::new();
    for r in 0..2 {
        let d = out.join(format!("replicate-{r}"));
        v.push(std::fs::read_to_string(d.join("log.jsonl")).unwrap());
        v.push(std::fs::read_to_string(d.join("population.json")).unwrap());
    }
    v
}

#[test]
fn evolution_is_identical_on_one_and_two_threads() {
    let (a, b) = (Scratch::absent("search-t1"), Scratch::absent("search-t2"));
    for (dir, threads) in [(&a, "1"), (&b, "2")] {
        let st = Command::new(bin()).args(evolve_args(dir)).env("RAYON_NUM_THREADS", threads).output().unwrap();
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    }
    let (oa, ob) = (outcome(&a), outcome(&b));
    assert!(oa[0].lines().count() == 40);
    assert_eq!(oa, ob);
}

#[test]
fn a_killed_run_resumes_to_the_uninterrupted_result() {
    let (whole, killed) = (Scratch::absent("search-whole"), Scratch::absent("search-killed"));
    let st = Command::new(bin()).args(evolve_args(&whole)).output().unwrap();
    assert!(st.status.success());
    // Kill the second run once replicate 0 has checkpointed a few generations.
    let mut child = Command::new(bin()).args(evolve_args(&killed)).spawn().unwrap();
    let log = killed.join("replicate-0").join("log.jsonl");
    let t0 = std::time::Instant::now();
    loop {
        let lines = std::fs::read_to_string(&log).map(|s| s.lines().count()).unwrap_or(0);
        if lines >= 8 || t0.elapsed().as_secs() > 60 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let lines = std::fs::read_to_string(&log).unwrap().lines().count();
    assert!(lines < 40 || !killed.join("summary.json").exists(), "the run was killed before finishing");
    let mut args = evolve_args(&killed);
    args.push("--resume".into());
    let st = Command::new(bin()).args(&args).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    assert_eq!(outcome(&whole), outcome(&killed));
    // The cache survives too: the counts of evaluations and hits agree.
    let count = |d: &Path| std::fs::read_to_string(d.join("replicate-0/evaluations.jsonl")).unwrap().lines().count();
    assert_eq!(count(&whole), count(&killed));
}

#[test]
fn random_search_writes_its_files_and_is_reproducible() {
    let (a, b) = (Scratch::absent("search-rs-a"), Scratch::absent("search-rs-b"));
    for (d, threads) in [(&a, "1"), (&b, "2")] {
        let st = Command::new(bin())
            .args([
                "random-search",
                "--scene",
                "bandgap-mass",
                "--samples",
                "300",
                "--seed",
                "9",
                "--format",
                "json",
                "--out",
            ])
            .arg(d)
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert!(st.status.success());
        let summary: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
        assert_eq!(summary["stats"]["count"], 300);
        let best = summary["best"]["genome"].as_str().unwrap();
        assert_eq!(best.chars().filter(|&c| c == '0').count(), 9);
        for f in ["samples.jsonl", "summary.json", "histogram.svg", "histogram.png"] {
            assert!(d.join(f).exists(), "{f}");
        }
        let png = std::fs::read(d.join("histogram.png")).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    }
    assert_eq!(std::fs::read(a.join("samples.jsonl")).unwrap(), std::fs::read(b.join("samples.jsonl")).unwrap());
    // The mean of the samples file agrees with the summary.
    let text = std::fs::read_to_string(a.join("samples.jsonl")).unwrap();
    let fit: Vec<f64> = text
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["fitness"].as_f64().unwrap())
        .collect();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    let mean = fit.iter().sum::<f64>() / fit.len() as f64;
    assert!((mean - summary["stats"]["mean"].as_f64().unwrap()).abs() < 1e-12);
}

#[test]
fn report_redraws_figures_from_files_alone() {
    let d = Scratch::absent("search-report");
    let st = Command::new(bin())
        .args([
            "evolve",
            "--scene",
            "and-stiffness",
            "--population",
            "6",
            "--generations",
            "4",
            "--replicates",
            "2",
            "--out",
        ])
        .arg(&d)
        .output()
        .unwrap();
    assert!(st.status.success());
    let st = Command::new(bin()).arg("report").arg(&d).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    for f in ["fitness.png", "replicate-0/packing.png", "replicate-1/spectrum.svg", "replicate-0/response.png"] {
        let p = d.join(f);
        assert!(std::fs::metadata(&p).map(|m| m.len() > 1000).unwrap_or(false), "{f} missing or empty");
    }
    let bad = Command::new(bin()).args(["report", "/no/such/run"]).output().unwrap();
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("/no/such/run"));
    // summary.json is the run's manifest: a replicate file that is not the
    // one it was written with (a later run killed part-way, an edit) is named.
    let log = d.join("replicate-1/log.jsonl");
    let mut text = std::fs::read_to_string(&log).unwrap();
    let last = text.lines().last().unwrap().to_string();
    text.push_str(&last);
    text.push('\n');
    std::fs::write(&log, text).unwrap();
    let st = Command::new(bin()).arg("report").arg(&d).output().unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(!st.status.success() && err.contains("replicate-1/log.jsonl") && err.contains("summary.json"), "{err}");
    // A new run into the folder takes the completion mark away first.
    let st = Command::new(bin())
        .args(["evolve", "--scene", "and-stiffness", "--population", "6", "--generations", "3", "--stop-after", "1"])
        .arg("--replicates")
        .arg("1")
        .arg("--out")
        .arg(&d)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    assert!(!d.join("summary.json").exists(), "an unfinished run leaves no summary");
}

/// An evaluation's JSON without its wall-clock time.
fn without_time(e: &grainlogic::evaluate::Evaluation) -> serde_json::Value {
    let mut v = serde_json::to_value(e).unwrap();
    v.as_object_mut().unwrap().remove("seconds");
    v
}

#[test]
fn evaluating_genomes_together_gives_each_one_its_own_result_bit_for_bit() {
    use grainlogic::evaluate::{Evaluator, Options};
    // Mass presets share one packing, stiffness presets relax each genome;
    // the G11 variant simulates one case, so four genomes fill one run.
    let mut g11 = Scene::load("and-stiffness").unwrap();
    g11.scene.fitness.kind = grainlogic::scene::FitnessKind::G11;
    // The steady presets' evaluations go on side by side and share their
    // runs of lanes.
    let mut scenes: Vec<_> =
        ["and-mass", "and-stiffness", "xor-mass", "xor-stiffness", "and-mass-steady", "and-stiffness-steady"]
            .iter()
            .map(|n| Scene::load(n).unwrap())
            .collect();
    scenes.push(g11);
    for loaded in scenes {
        let name = loaded.scene.name.clone();
        let ev = Evaluator::new(loaded);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        // Seven genomes (three cases each: five four-lane runs, the last
        // one short) and a malformed one in their midst.
        let mut genomes: Vec<Genome> = (0..7).map(|_| Genome::random(ev.scene(), &mut rng)).collect();
        genomes.insert(3, Genome { bits: vec![1; 29], sizes: None, ports: None });
        // A mass scene's one relaxation is counted by the evaluation that
        // runs it: run it before both.
        ev.evaluate(&genomes[0], Options::default()).unwrap();
        let together = ev.evaluate_many(&genomes);
        assert_eq!(together.len(), genomes.len());
        for (g, t) in genomes.iter().zip(&together) {
            match (ev.evaluate(g, Options::default()), t) {
                (Ok(alone), Ok(t)) => {
                    let (a, b) = (without_time(&alone), without_time(t));
                    let differ: Vec<&String> =
                        a.as_object().unwrap().iter().filter(|(k, v)| b[k.as_str()] != **v).map(|(k, _)| k).collect();
                    assert!(differ.is_empty(), "{name}, genome {g}: {differ:?} differ: {a} vs {b}");
                    assert!(alone.work.cases > 0 && alone.work.steps > 0);
                }
                (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{name}"),
                (a, b) => panic!("{name}, genome {g}: alone {a:?}, together {b:?}"),
            }
        }
        assert!(together[3].is_err(), "{name}: the malformed genome fails in its place");
    }
}

/// `and-mass` with two objectives, AND-ness and the output's gain in case 11.
const PARETO_SCENE: &str = "and-mass-pareto.toml";

fn pareto_scene(dir: &Path) -> String {
    let text = grainlogic::scene::PRESETS.iter().find(|(n, _)| *n == "and-mass").unwrap().1;
    let text = text.replace("kind = \"and-ness\"", "kind = \"and-ness\"\nobjectives = [\"and-ness\", \"G11\"]");
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(PARETO_SCENE);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

fn nsga2_args(scene: &str, out: &Path) -> Vec<String> {
    let mut a = evolve_args(out);
    a[2] = scene.to_string();
    a[6] = "12".into();
    a.extend(["--algorithm".to_string(), "nsga2".to_string()]);
    a
}

#[test]
fn nsga2_is_identical_on_one_and_two_threads_resumes_exactly_and_logs_its_fronts() {
    let base = Scratch::absent("nsga2-scene");
    let scene = pareto_scene(&base);
    let (a, b, c) = (Scratch::absent("nsga2-t1"), Scratch::absent("nsga2-t2"), Scratch::absent("nsga2-stopped"));
    let mut printed = String::new();
    for (dir, threads) in [(&a, "1"), (&b, "2")] {
        let st = Command::new(bin()).args(nsga2_args(&scene, dir)).env("RAYON_NUM_THREADS", threads).output().unwrap();
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
        printed = String::from_utf8_lossy(&st.stdout).into_owned();
    }
    let mut stopped = nsga2_args(&scene, &c);
    stopped.extend(["--stop-after".to_string(), "4".to_string()]);
    assert!(Command::new(bin()).args(&stopped).output().unwrap().status.success());
    let mut resumed = nsga2_args(&scene, &c);
    resumed.push("--resume".into());
    let st = Command::new(bin()).args(&resumed).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let (oa, ob, oc) = (outcome(&a), outcome(&b), outcome(&c));
    assert_eq!(oa[0].lines().count(), 12);
    assert_eq!(oa, ob, "one and two threads");
    assert_eq!(oa, oc, "stopped and resumed");
    // Every generation logs a front of mutually non-dominated designs,
    // whose best AND-ness never falls (the front is kept whole).
    let mut best = 0.0;
    for line in oa[0].lines() {
        let log: grainlogic::search::GenerationLog = serde_json::from_str(line).unwrap();
        assert!(!log.front.is_empty());
        for p in &log.front {
            assert_eq!(p.objectives.len(), 2);
            assert!(log.front.iter().all(|q| !grainlogic::search::nsga2::dominates(&q.objectives, &p.objectives)));
        }
        let top = log.front.iter().map(|p| p.objectives[0]).fold(0.0, f64::max);
        assert!(top >= best, "generation {}: the front's best AND-ness fell from {best} to {top}", log.generation);
        best = top;
    }
    // The summary names the algorithm and the objectives; AFPO's files do not.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["algorithm"], "nsga2");
    assert_eq!(summary["objectives"], serde_json::json!(["and-ness", "G11"]));
    assert!(!summary["replicates"][0]["front"].as_array().unwrap().is_empty());
    // The best design is printed with its objectives, as the summary holds them.
    let o: Vec<f64> = summary["best"]["objectives"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let line = format!("  objectives: and-ness = {:.6}, G11 = {:.6}", o[0], o[1]);
    assert!(printed.lines().any(|l| l == line), "{line:?} not in\n{printed}");
    // A checkpoint of one algorithm is not resumed by the other.
    let mut afpo = evolve_args(&c);
    afpo[2] = scene.clone();
    afpo[6] = "12".into();
    afpo.push("--resume".into());
    std::fs::remove_file(c.join("summary.json")).unwrap();
    for r in 0..2 {
        std::fs::remove_file(c.join(format!("replicate-{r}/result.json"))).unwrap();
    }
    let st = Command::new(bin()).args(&afpo).output().unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(!st.status.success() && err.contains("checkpoint.json") && err.contains("algorithm nsga2"), "{err}");
}

#[test]
fn an_objective_the_scene_cannot_compute_is_refused_with_its_key() {
    let text = grainlogic::scene::PRESETS.iter().find(|(n, _)| *n == "and-mass").unwrap().1;
    for (objectives, says) in [
        ("[\"and-ness\", \"G12\"]", "unknown name \"G12\""),
        ("[\"gain(\\\"11\\\", 8)\"]", "omega = 8: not a frequency of the drive"),
        ("[\"xor@8\"]", "not a frequency of the drive"),
        ("[\"frobnicate(G11)\"]", "unknown function \"frobnicate\""),
        ("[\"(G11\"]", "syntax error"),
        ("[\"G11\", \"periodic\"]", "only the estimator \"steady\" measures"),
    ] {
        let t = text.replace("kind = \"and-ness\"", &format!("kind = \"and-ness\"\nobjectives = {objectives}"));
        let e = Scene::from_toml(&t, "test.toml").unwrap_err().to_string();
        assert!(e.contains("fitness.objectives") && e.contains(says), "{objectives}: {e}");
    }
    // The cases and modes the objectives read are simulated.
    let t = text.replace("kind = \"and-ness\"", "kind = \"g11\"\nobjectives = [\"G10 - G01\", \"band_gap\"]");
    let s = Scene::from_toml(&t, "test.toml").unwrap();
    assert_eq!(s.simulated_cases(), grainlogic::scene::Case::ALL.to_vec());
    assert!(s.fitness.reads_modes(s.ports.case_set()));
    // `gain(case, omega)` at the drive's frequency may read any case.
    let t = text.replace("kind = \"and-ness\"", "kind = \"g11\"\nobjectives = [\"gain(\\\"10\\\", 7)\"]");
    let s = Scene::from_toml(&t, "test.toml").unwrap();
    assert_eq!(s.simulated_cases(), grainlogic::scene::Case::ALL.to_vec());
}

#[test]
fn objectives_in_steady_state_are_read_by_the_fitnesss_pessimistic_rule() {
    // Two of this design's cases are aperiodic (checked below): its
    // AND-ness objective must be its fitness, and its G11 objective the low
    // end of G11's error bar, so that noise wins neither.
    let mut s = Scene::load("and-mass-steady-pareto").unwrap();
    s.scene.fitness.objectives.push("periodic".into());
    let ev = grainlogic::Evaluator::new(s);
    let g = ev.genome("011111011111001110011110110101").unwrap();
    let e = ev.evaluate(&g, grainlogic::evaluate::Options::default()).unwrap();
    let steady = e.steady.as_ref().unwrap();
    assert_eq!(steady["11"].status, "aperiodic");
    assert_eq!(e.objectives.len(), 3);
    let periodic = steady.values().filter(|c| c.status == "periodic").count();
    assert!(periodic < 3);
    assert_eq!(e.objectives[2], periodic as f64, "the periodic cases, counted");
    assert_eq!(e.objectives[0], e.fitness.value);
    let g11 = e.gains.get(grainlogic::scene::Case::C11).unwrap();
    let err = steady["11"].error.unwrap();
    assert!(err > 0.0 && (e.objectives[1] - (g11 - err)).abs() < 1e-15, "{} vs {g11} - {err}", e.objectives[1]);
    // The paper-numerics fitness of the same physics has no such bars: its
    // objectives are the plain values.
    let mut s = Scene::load("and-mass").unwrap();
    s.scene.fitness.objectives = vec!["and-ness".into(), "G11".into()];
    let ev = grainlogic::Evaluator::new(s);
    let e = ev.evaluate(&g, grainlogic::evaluate::Options::default()).unwrap();
    assert_eq!(e.objectives, vec![e.fitness.value, e.gains.get(grainlogic::scene::Case::C11).unwrap()]);
}

#[test]
fn afpo_on_a_scene_with_objectives_ignores_them() {
    // AFPO ranks by the fitness alone: its members carry no objectives and
    // its logs no front, whatever objectives the scene lists.
    let base = Scratch::absent("afpo-objectives-scene");
    let scene = pareto_scene(&base);
    let out = Scratch::absent("afpo-objectives");
    let mut args = evolve_args(&out);
    args[2] = scene;
    args[6] = "3".into();
    let st = Command::new(bin()).args(&args).output().unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let log = std::fs::read_to_string(out.join("replicate-0/log.jsonl")).unwrap();
    assert!(!log.contains("front") && !log.contains("unscored"), "{log}");
    let pop = std::fs::read_to_string(out.join("replicate-0/population.json")).unwrap();
    assert!(!pop.contains("objectives"), "{pop}");
    // The records keep the objectives the evaluator computed.
    let evals = std::fs::read_to_string(out.join("replicate-0/evaluations.jsonl")).unwrap();
    assert!(evals.lines().all(|l| l.contains("\"objectives\":[")), "{evals}");
}

/// `and-mass` with its ports as genes (inputs on the bottom row, the output
/// on the top row).
fn free_ports(rule: &str) -> Scene {
    let mut s = Scene::load("and-mass").unwrap().scene;
    s.genome.ports = match rule {
        "rows" => grainlogic::scene::PortGenes::Rows,
        _ => grainlogic::scene::PortGenes::Anywhere,
    };
    s.validate().unwrap();
    s
}

#[test]
fn a_genome_that_places_its_ports_is_the_scene_with_those_ports_bit_for_bit() {
    use grainlogic::evaluate::{Evaluator, Options};
    use grainlogic::LoadedScene;
    let loaded = |scene: Scene| LoadedScene { source: scene.to_toml(), scene, preset: None, origin: "test".into() };
    let scene = free_ports("rows");
    let ev = Evaluator::new(loaded(scene.clone()));
    let bits = "010101111111000110101110111110";
    for (inputs, output) in [(vec![0, 5], 24), (vec![3, 1], 29), (vec![2, 4], 27)] {
        let text = format!("{bits}:{}:{output}", inputs.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(","));
        let g = Genome::parse(&text, &scene).unwrap();
        assert_eq!(g.to_string(), text, "written as read");
        let placed = ev.evaluate(&g, Options::default()).unwrap();
        // The same design in a scene whose [ports] are those ports.
        let mut fixed = Scene::load("and-mass").unwrap().scene;
        fixed.ports.inputs = inputs.clone();
        fixed.ports.output = output;
        let plain = Genome::parse(bits, &fixed).unwrap();
        let want = Evaluator::new(loaded(fixed)).evaluate(&plain, Options::default()).unwrap();
        for c in grainlogic::scene::Case::ALL {
            assert_eq!(placed.gains.get(c).unwrap().to_bits(), want.gains.get(c).unwrap().to_bits(), "{text} {c:?}");
        }
        assert_eq!(placed.fitness.value.to_bits(), want.fitness.value.to_bits());
        // Together with other genomes, the same again.
        let together = ev.evaluate_many(&[plain.clone(), g.clone()]);
        assert_eq!(together[1].as_ref().unwrap().gains, placed.gains, "{text}");
    }
    // Another port layout gives another response.
    let a = ev.evaluate(&Genome::parse(&format!("{bits}:0,5:24"), &scene).unwrap(), Options::default()).unwrap();
    let b = ev.evaluate(&Genome::parse(&format!("{bits}:1,5:24"), &scene).unwrap(), Options::default()).unwrap();
    assert_ne!(a.gains, b.gains);
}

#[test]
fn random_and_mutated_genomes_place_valid_ports_and_move_them() {
    for rule in ["rows", "anywhere"] {
        let scene = free_ports(rule);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut moved, mut sites) = (0, std::collections::BTreeSet::new());
        for _ in 0..500 {
            let g = Genome::random(&scene, &mut rng);
            let p = g.ports.clone().expect("random genomes place ports where they are genes");
            assert!(Genome::parse(&g.to_string(), &scene).is_ok(), "{rule}: {g}");
            let m = grainlogic::search::mutate(&scene, &g, 0.3, &mut rng);
            Genome::parse(&m.to_string(), &scene).unwrap_or_else(|e| panic!("{rule}: mutant {m}: {e}"));
            moved += usize::from(m.ports != g.ports);
            sites.extend(p.inputs.iter().copied());
            if rule == "rows" {
                assert!(p.inputs.iter().all(|&i| i < 6) && (24..30).contains(&p.output), "{rule}: {g}");
            }
        }
        assert!(moved > 100, "{rule}: mutation moved ports in {moved} of 500");
        let expected = if rule == "rows" { 6 } else { 30 };
        assert_eq!(sites.len(), expected, "{rule}: every site is drawn");
    }
    // A scene whose ports are fixed: the genome's bits only.
    let fixed = Scene::load("and-mass").unwrap().scene;
    assert!(Genome::random(&fixed, &mut ChaCha8Rng::seed_from_u64(3)).ports.is_none());
}

#[test]
fn size_genes_set_each_disk_and_relax_each_packing_and_one_size_is_the_plain_scene() {
    use grainlogic::evaluate::{Evaluator, Options};
    use grainlogic::LoadedScene;
    let loaded = |scene: Scene| LoadedScene { source: scene.to_toml(), scene, preset: None, origin: "test".into() };
    let bits = "010101111111000110101110111110";
    let plain_scene = Scene::load("and-mass").unwrap().scene;
    let mut sized = plain_scene.clone();
    sized.genome.sizes = Some([1.0, 1.12]);
    sized.validate().unwrap();
    assert!(sized.genome_moves_equilibrium(), "sizes move the packing, even with a mass contrast");
    let ev = Evaluator::new(loaded(sized.clone()));
    // Every disk of the first size, 1.0 D: the plain scene, bit for bit.
    let zeros = Genome::parse(&format!("{bits}/{}", "0".repeat(30)), &sized).unwrap();
    let want = Evaluator::new(loaded(plain_scene.clone()))
        .evaluate(&Genome::parse(bits, &plain_scene).unwrap(), Options::default())
        .unwrap();
    let got = ev.evaluate(&zeros, Options::default()).unwrap();
    assert_eq!(got.gains, want.gains);
    assert_eq!(got.relaxed.x, want.relaxed.x);
    // Larger disks push the packing apart: another equilibrium, relaxed
    // for this genome, with contacts that still hold (no disk is free).
    let text = format!("{bits}/{}", "011010011100101000111010010110");
    let g = Genome::parse(&text, &sized).unwrap();
    assert_eq!(g.to_string(), text);
    let e = ev.evaluate(&g, Options::default()).unwrap();
    assert!(e.relaxation.converged && e.work.relaxations == 1, "{:?}", e.relaxation);
    let moved = e.relaxed.x.iter().zip(&want.relaxed.x).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    assert!(moved > 1e-4, "the packing moved by {moved}");
    assert_ne!(e.gains, want.gains);
    // Random and mutated genomes carry valid sizes, and mutation flips some.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut flipped = 0;
    for _ in 0..200 {
        let g = Genome::random(&sized, &mut rng);
        let m = grainlogic::search::mutate(&sized, &g, 0.05, &mut rng);
        assert_eq!(Genome::parse(&m.to_string(), &sized).unwrap(), m);
        flipped += m.sizes.as_ref().unwrap().iter().zip(g.sizes.as_ref().unwrap()).filter(|(a, b)| a != b).count();
    }
    assert!((150..450).contains(&flipped), "{flipped} of 6000 size bits flipped at rate 0.05");
}

#[test]
fn a_scene_with_several_outputs_reads_each_as_a_scene_with_that_output_would() {
    use grainlogic::evaluate::{Evaluator, Options};
    use grainlogic::scene::{Case, Ports};
    use grainlogic::LoadedScene;
    let loaded = |scene: Scene| LoadedScene { source: scene.to_toml(), scene, preset: None, origin: "test".into() };
    let one = |base: &Scene, output: usize| {
        let mut s = base.clone();
        (s.ports.output, s.ports.more_outputs) = (output, Vec::new());
        s.fitness.objectives.clear();
        Evaluator::new(loaded(s))
    };
    // Written as a list, read back as the same ports.
    let mut paper = Scene::load("and-mass").unwrap().scene;
    paper.ports.more_outputs = vec![25, 20];
    assert!(paper.to_toml().contains("output = [27, 25, 20]"), "{}", paper.to_toml());
    let back: Ports = Scene::from_toml(&paper.to_toml(), "test").unwrap().ports;
    assert_eq!(back, paper.ports);
    assert_eq!(back.outputs(), [27, 25, 20]);
    // The paper numerics: each output's gains bit for bit, the built-in
    // fitness of the first.
    let bits = "111111111101000100101111100100";
    let ev = Evaluator::new(loaded(paper.clone()));
    let g = ev.genome(bits).unwrap();
    let all = ev.evaluate(&g, Options::default()).unwrap();
    for (k, output) in [27, 25, 20].into_iter().enumerate() {
        let single = one(&paper, output).evaluate(&g, Options::default()).unwrap();
        assert_eq!(all.frequencies[k].output, Some(output));
        assert_eq!(all.frequencies[k].gains, single.gains, "output {output}");
        if k == 0 {
            assert_eq!(all.gains, single.gains);
            assert_eq!(all.fitness.value.to_bits(), single.fitness.value.to_bits());
        }
    }
    // In steady state at two frequencies: each output's gains to the
    // estimator's tolerance, and a gate objective read at the output it names.
    let mut steady = Scene::load("and-xor-mass-steady").unwrap().scene;
    steady.ports.more_outputs = vec![25];
    steady.fitness.objectives = vec!["and@7".into(), "xor@10.5:25".into(), "gain(11, 7, 25)".into()];
    steady.validate().unwrap();
    let design = "110000101100101111010101111111";
    let ev = Evaluator::new(loaded(steady.clone()));
    let g = ev.genome(design).unwrap();
    let both = ev.evaluate(&g, Options::default()).unwrap();
    assert_eq!(both.frequencies.len(), 4, "two outputs at two frequencies");
    let at = |e: &grainlogic::Evaluation, omega: f64, output: Option<usize>| {
        e.frequencies.iter().find(|a| a.omega == omega && (output.is_none() || a.output == output)).unwrap().gains
    };
    let s25 = one(&steady, 25).evaluate(&g, Options::default()).unwrap();
    let s27 = one(&steady, 27).evaluate(&g, Options::default()).unwrap();
    for (output, single) in [(27, &s27), (25, &s25)] {
        for omega in [7.0, 10.5] {
            let (a, b) = (at(&both, omega, Some(output)), at(single, omega, None));
            for (c, v) in b.iter() {
                assert!((a[c] - v).abs() <= 2e-6 * v.abs(), "output {output} at {omega} {c:?}: {} vs {v}", a[c]);
            }
        }
    }
    let xor = |g: &grainlogic::evaluate::Gains| (g[Case::C10] + g[Case::C01]) / (2.0 * g[Case::C11]);
    assert!((both.objectives[1] / xor(&at(&s25, 10.5, None)) - 1.0).abs() < 1e-5, "{:?}", both.objectives);
    assert!((both.objectives[2] / at(&s25, 7.0, None)[Case::C11] - 1.0).abs() < 2e-6);
    let and = |g: &grainlogic::evaluate::Gains| 2.0 * g[Case::C11] / (g[Case::C10] + g[Case::C01]);
    assert!((both.objectives[0] / and(&at(&s27, 7.0, None)) - 1.0).abs() < 1e-5);
}
