//! Property-based tests of untrusted input: mutated scenes and mutated
//! recordings give a valid result or a clear error that names the input,
//! never a panic or a NaN result.

use grainlogic::recording::analyse::{analyse, AnalyseOptions};
use grainlogic::recording::Recording;
use grainlogic::Scene;
use proptest::prelude::*;
use std::path::{Path, PathBuf};

/// Values a hostile scene may hold in place of a number.
fn hostile_number() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("9223372036854775807".to_string()),
        Just("1e308".to_string()),
        Just("\"text\"".to_string()),
        Just("[]".to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| format!("{v:?}")),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// One value of a preset replaced: the scene parses and validates, or
    /// the error names the origin; a scene that is accepted has finite,
    /// positive steps and a drive that can be measured.
    #[test]
    fn a_mutated_preset_is_valid_or_refused_clearly(
        preset in 0usize..5,
        line in 0usize..80,
        value in hostile_number(),
    ) {
        let (name, text) = grainlogic::scene::PRESETS[preset];
        let lines: Vec<&str> = text.lines().collect();
        let k = line % lines.len();
        let Some((key, _)) = lines[k].split_once(" = ") else { return Ok(()) };
        let mut mutated: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
        mutated[k] = format!("{key} = {value}");
        let origin = format!("mutated {name}");
        match Scene::from_toml(&mutated.join("\n"), &origin) {
            Ok(scene) => {
                prop_assert!(scene.validate().is_ok());
                if scene.needs_dynamics() {
                    prop_assert!(scene.drive.amplitude.is_finite() && scene.drive.amplitude > 0.0);
                    prop_assert!(scene.integration.steps <= grainlogic::scene::limits::STEPS);
                }
            }
            Err(e) => prop_assert!(e.to_string().contains(&origin), "{e}"),
        }
    }
}

fn golden() -> (PathBuf, Vec<u8>) {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/golden/golden-v1-drive-output.mcap");
    let bytes = std::fs::read(&p).unwrap();
    (p, bytes)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// Bytes of a recording flipped, overwritten by a little-endian u64 or
    /// cut off: reading it whole or for its signals, and analysing it,
    /// gives a result whose gains are finite, or an error naming the file.
    #[test]
    fn a_damaged_recording_reads_or_fails_clearly(
        at in 0usize..254_721,
        how in 0u8..3,
        word in any::<u64>(),
    ) {
        let (_, mut bytes) = golden();
        let at = at % bytes.len();
        match how {
            0 => bytes[at] ^= 0xff,
            1 => {
                let end = (at + 8).min(bytes.len());
                bytes[at..end].copy_from_slice(&word.to_le_bytes()[..end - at]);
            }
            _ => bytes.truncate(at),
        }
        let dir = std::env::temp_dir().join(format!("grainlogic-{}-prop-rec", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("damaged-{at}-{how}.mcap"));
        std::fs::write(&path, &bytes).unwrap();
        for signals in [false, true] {
            let read = if signals { Recording::read_signals(&path) } else { Recording::read(&path) };
            match read {
                Ok(rec) => {
                    if let Ok(e) = analyse(&rec, AnalyseOptions::default()) {
                        prop_assert!(e.gains.values().all(f64::is_finite), "{:?}", e.gains);
                        prop_assert!(e.fitness.value.is_finite());
                    }
                }
                Err(e) => prop_assert!(e.to_string().contains("damaged-"), "{e}"),
            }
        }
        let _ = std::fs::remove_file(&path);
    }
}
