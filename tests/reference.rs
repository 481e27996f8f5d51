//! The paper presets against values computed by the published code
//! (`tests/data/published-code.jsonl`, `tests/data/bandgap-published-code.json`).

use grainlogic::scene::Case;
use grainlogic::{Evaluator, Options, Scene};
use serde_json::Value;

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

fn preset_for(kind: &str) -> &'static str {
    match kind {
        "stiffness" => "and-stiffness",
        "mass" => "and-mass",
        other => panic!("unknown kind {other}"),
    }
}

fn reference_lines() -> Vec<Value> {
    let text = include_str!("data/published-code.jsonl");
    text.lines().filter(|l| !l.trim().is_empty()).map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

#[test]
fn gate_presets_reproduce_the_published_code() {
    let lines = reference_lines();
    assert!(lines.len() >= 6);
    for r in lines {
        let kind = r["kind"].as_str().unwrap();
        let ev = Evaluator::new(Scene::load(preset_for(kind)).unwrap());
        let g = ev.genome(r["genome"].as_str().unwrap()).unwrap();
        let e = ev.evaluate(&g, Options { modes: true, ..Options::default() }).unwrap();
        let (rx, ry) = (floats(&r["relaxed_x"]), floats(&r["relaxed_y"]));
        for i in 0..30 {
            assert!((e.relaxed.x[i] - rx[i]).abs() < 1e-9, "{kind} {}: relaxed x[{i}]", g);
            assert!((e.relaxed.y[i] - ry[i]).abs() < 1e-9, "{kind} {}: relaxed y[{i}]", g);
        }
        for c in Case::ALL {
            let (key, want) = (c.gain_key(), r[c.gain_key()].as_f64().unwrap());
            assert!(rel(e.gains[c], want) < 1e-6, "{kind} {g}: {key} {} vs {want}", e.gains[c]);
        }
        let and = grainlogic::evaluate::fitness::and_ness(e.gains[Case::C11], e.gains[Case::C10], e.gains[Case::C01]);
        let xor = grainlogic::evaluate::fitness::xor_ness(e.gains[Case::C11], e.gains[Case::C10], e.gains[Case::C01]);
        assert!(rel(and, r["and_ness"].as_f64().unwrap()) < 1e-6, "{kind} {g}: and-ness");
        assert!(rel(xor, r["xor_ness"].as_f64().unwrap()) < 1e-6, "{kind} {g}: xor-ness");
        assert!(rel(e.fitness.value, r["and_ness"].as_f64().unwrap()) < 1e-6);
        let bg = e.band_gap.unwrap();
        assert!(rel(bg.width, r["band_gap"].as_f64().unwrap()) < 1e-6, "{kind} {g}: band gap");
        assert!(rel(bg.low, r["gap_low"].as_f64().unwrap()) < 1e-6);
        assert!(rel(bg.high, r["gap_high"].as_f64().unwrap()) < 1e-6);
        let freqs = floats(&r["eigenfrequencies"]);
        let ours = e.eigenfrequencies.unwrap();
        assert_eq!(ours.len(), freqs.len(), "{kind} {g}: number of modes");
        for (a, b) in ours.iter().zip(&freqs) {
            assert!(rel(*a, *b) < 1e-6, "{kind} {g}: eigenfrequency {a} vs {b}");
        }
    }
}

#[test]
fn xor_presets_score_the_same_gains_by_xor_ness() {
    for r in reference_lines() {
        let kind = r["kind"].as_str().unwrap();
        let preset = if kind == "mass" { "xor-mass" } else { "xor-stiffness" };
        let ev = Evaluator::new(Scene::load(preset).unwrap());
        let g = ev.genome(r["genome"].as_str().unwrap()).unwrap();
        let e = ev.evaluate(&g, Options::default()).unwrap();
        assert!(rel(e.fitness.value, r["xor_ness"].as_f64().unwrap()) < 1e-6, "{preset} {g}");
        assert!(e.band_gap.is_none(), "no modes unless asked");
    }
}

#[test]
fn the_correct_pair_search_differs_on_the_neighbour_list_genome() {
    // Line 4 depends on the published list's missed contacts (reference README).
    let r = &reference_lines()[3];
    let text = Scene::load("and-stiffness")
        .unwrap()
        .scene
        .to_toml()
        .replace("neighbor_list = \"published\"", "neighbor_list = \"exact\"");
    let scene = Scene::from_toml(&text, "exact variant").unwrap();
    assert_eq!(scene.integration.neighbor_list, grainlogic::scene::NeighborList::Exact);
    let ev = Evaluator::new(grainlogic::LoadedScene { scene, source: text, preset: None, origin: "test".into() });
    let g = ev.genome(r["genome"].as_str().unwrap()).unwrap();
    let e = ev.evaluate(&g, Options::default()).unwrap();
    let worst = Case::ALL.iter().map(|&c| rel(e.gains[c], r[c.gain_key()].as_f64().unwrap())).fold(0.0, f64::max);
    assert!(worst > 1e-4, "the exact search should change some gain, changed at most {worst:.2e}");
}

#[test]
fn bandgap_preset_reproduces_the_published_code() {
    let r: Value = serde_json::from_str(include_str!("data/bandgap-published-code.json")).unwrap();
    let ev = Evaluator::new(Scene::load("bandgap-mass").unwrap());
    let (rx, ry) = (floats(&r["relaxed_x"]), floats(&r["relaxed_y"]));
    for s in r["samples"].as_array().unwrap() {
        let light: Vec<usize> = s["light"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
        let genome: String = (0..30).map(|i| if light.contains(&i) { '0' } else { '1' }).collect();
        let e = ev.evaluate(&ev.genome(&genome).unwrap(), Options::default()).unwrap();
        for i in 0..30 {
            assert!((e.relaxed.x[i] - rx[i]).abs() < 1e-9 && (e.relaxed.y[i] - ry[i]).abs() < 1e-9);
        }
        let bg = e.band_gap.unwrap();
        assert!(rel(bg.width, s["band_gap"].as_f64().unwrap()) < 1e-6, "{genome}: {} vs {}", bg.width, s["band_gap"]);
        assert!(rel(bg.low, s["gap_low"].as_f64().unwrap()) < 1e-6);
        assert!(rel(bg.high, s["gap_high"].as_f64().unwrap()) < 1e-6);
        assert_eq!(e.eigenfrequencies.unwrap().len(), s["n_modes"].as_u64().unwrap() as usize);
        assert_eq!(e.work.cases, 0, "the band-gap scene simulates no dynamics");
    }
    assert_eq!(ev.relaxations(), 1, "one relaxation for a mass-contrast scene");
}
