//! What the integration tests share (each test file uses a part of it).
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// A test's own scratch folder, `grainlogic-PID-NAME` in the system's
/// temporary folder, empty at the start. It is removed when the test
/// passes and kept, with its path printed, when the test fails, so that
/// its files can be looked at. Tests running at once need distinct names.
pub struct Scratch(PathBuf);

impl Scratch {
    /// The folder, made empty.
    pub fn new(name: &str) -> Scratch {
        let s = Scratch::absent(name);
        std::fs::create_dir_all(&s.0).expect("a scratch folder can be made");
        s
    }

    /// The folder's path, with nothing there yet (for a command that makes
    /// the folder itself).
    pub fn absent(name: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("grainlogic-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        Scratch(d)
    }

    /// Write `text` to the file `name` in the folder; returns its path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).expect("a scratch file can be written");
        p
    }
}

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("the failed test's files are kept in {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Run the `grainlogic` binary; panics with its output unless it succeeds.
/// Returns its standard output.
pub fn grainlogic_ok(args: &[&str]) -> String {
    let out =
        std::process::Command::new(env!("CARGO_BIN_EXE_grainlogic")).args(args).output().expect("the binary runs");
    assert!(
        out.status.success(),
        "grainlogic {}: {}\n{}{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Run the `grainlogic` binary expecting it to fail; returns its stderr.
pub fn grainlogic_fails(args: &[&str]) -> String {
    let out =
        std::process::Command::new(env!("CARGO_BIN_EXE_grainlogic")).args(args).output().expect("the binary runs");
    assert!(
        !out.status.success(),
        "grainlogic {} succeeded:\n{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A JSON value with its wall times set aside: `seconds`,
/// `seconds_per_eval`, a checkpoint's `digest` (it covers `seconds`), and
/// the digests of a summary's `files` (those of files holding wall times
/// differ; the files themselves are compared one by one).
fn without_timings(v: serde_json::Value) -> serde_json::Value {
    use serde_json::Value;
    match v {
        Value::Object(m) => Value::Object(
            m.into_iter()
                .filter(|(k, _)| !matches!(k.as_str(), "seconds" | "seconds_per_eval" | "digest"))
                .map(|(k, x)| match (k.as_str(), x) {
                    ("files", Value::Object(f)) => (k, Value::Array(f.keys().cloned().map(Value::String).collect())),
                    (_, x) => (k, without_timings(x)),
                })
                .collect(),
        ),
        Value::Array(a) => Value::Array(a.into_iter().map(without_timings).collect()),
        x => x,
    }
}

/// Text with its wall times set aside: a number followed by `s` or `minutes`.
fn text_without_timings(t: &str) -> String {
    t.lines()
        .map(|l| {
            let w: Vec<&str> = l.split(' ').collect();
            (0..w.len())
                .map(|i| {
                    let unit = w.get(i + 1).map(|u| u.trim_end_matches([',', ';', ')']));
                    if matches!(unit, Some("s" | "minutes")) && w[i].trim_start_matches('(').parse::<f64>().is_ok() {
                        "T"
                    } else {
                        w[i]
                    }
                })
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Every file under a folder, by relative path.
pub fn files_under(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_string_lossy().into_owned());
            }
        }
    }
    out.sort();
    out
}

/// Two run folders hold the same files with the same contents, wall times
/// aside (see `without_timings`); files under the folders `skip` names
/// (the tasks' own: `shards`, `slurm`) and the files of `only_in_b` are
/// not compared. Every other file is compared byte for byte.
pub fn assert_same_run(a: &Path, b: &Path, skip: &[&str]) {
    let keep = |f: &String| !skip.iter().any(|s| f.starts_with(&format!("{s}/")) || f == s);
    let fa: Vec<String> = files_under(a).into_iter().filter(keep).collect();
    let fb: Vec<String> = files_under(b).into_iter().filter(keep).collect();
    assert_eq!(fa, fb, "the two runs wrote different sets of files ({} and {})", a.display(), b.display());
    for f in &fa {
        let (x, y) = (std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap());
        if x == y {
            continue;
        }
        if f.ends_with(".json") || f.ends_with(".jsonl") {
            let parse = |bytes: &[u8]| -> Vec<serde_json::Value> {
                String::from_utf8_lossy(bytes)
                    .lines()
                    .filter(|l| !l.trim().is_empty())
                    .map(|l| without_timings(serde_json::from_str(l).unwrap_or(serde_json::Value::String(l.into()))))
                    .collect()
            };
            let whole = |bytes: &[u8]| serde_json::from_slice::<serde_json::Value>(bytes).ok().map(without_timings);
            match (whole(&x), whole(&y)) {
                (Some(p), Some(q)) => assert_eq!(p, q, "{f} differs beyond its wall times"),
                _ => assert_eq!(parse(&x), parse(&y), "{f} differs beyond its wall times"),
            }
        } else if f.ends_with(".mcap") {
            // A recording holds its evaluation's wall time (so its bytes
            // and even its size differ): compared as `analyse` reads it back,
            // the gains recomputed from its signals.
            let read = |p: &Path| -> serde_json::Value {
                let text = grainlogic_ok(&["analyse", "--format", "json", p.to_str().unwrap()]);
                without_timings(serde_json::from_str(&text).unwrap())
            };
            assert_eq!(read(&a.join(f)), read(&b.join(f)), "{f} differs beyond its wall times");
        } else if f.ends_with(".md") || f.ends_with(".txt") {
            let (p, q) = (String::from_utf8_lossy(&x), String::from_utf8_lossy(&y));
            assert_eq!(text_without_timings(&p), text_without_timings(&q), "{f} differs beyond its wall times");
        } else {
            panic!("{f} differs between {} and {}", a.display(), b.display());
        }
    }
}
