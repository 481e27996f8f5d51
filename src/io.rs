//! Files: atomic writes (temporary file, then rename), JSON lines, CSV fields.

use crate::error::Error;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::io::Write;
use std::path::Path;

fn io_err(path: &Path, source: std::io::Error) -> Error {
    Error::Io { path: path.display().to_string(), source }
}

/// Write `bytes` to `path` atomically: a temporary file in the same folder,
/// flushed to disk, then renamed over the target. A crash leaves either the
/// old file or the new one, never a partial file under the final name.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    }
    remove_stale_temps(path);
    let tmp = temp_name(path);
    let mut f = std::fs::File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
    f.write_all(bytes).map_err(|e| io_err(&tmp, e))?;
    f.sync_all().map_err(|e| io_err(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| io_err(path, e))
}

/// The temporary name used while `path` is being written.
pub fn temp_name(path: &Path) -> std::path::PathBuf {
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(format!(".{}.tmp", std::process::id()));
    path.with_file_name(name)
}

/// Remove what writers of `path` that were killed before their rename left
/// behind: `NAME.PID.tmp` files of processes that no longer run. Called
/// before each write of `path`, so that a killed run's temporary files go
/// with the next run that writes the same target.
pub fn remove_stale_temps(path: &Path) {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else { return };
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    let prefix = format!("{}.", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let file = e.file_name();
        let pid = file.to_str().and_then(|f| f.strip_prefix(&prefix)?.strip_suffix(".tmp")?.parse::<u32>().ok());
        if pid.is_some_and(|p| p != std::process::id() && !running(p)) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Whether process `pid` still runs (where the system cannot tell, it is
/// taken to run, and its files are kept).
fn running(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}

/// Write a value as pretty JSON, atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), Error> {
    let mut text = serde_json::to_string_pretty(value).expect("serializable");
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// Read a JSON file, naming the file in any error.
pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::Invalid(format!("{}: not the expected JSON: {e}", path.display())))
}

/// Values as JSON lines, one value a line.
pub fn jsonl<T: Serialize>(values: &[T]) -> String {
    let mut text = String::new();
    for v in values {
        text.push_str(&serde_json::to_string(v).expect("serializable"));
        text.push('\n');
    }
    text
}

/// Write values as JSON lines, atomically.
pub fn write_jsonl<T: Serialize>(path: &Path, values: &[T]) -> Result<(), Error> {
    write_atomic(path, jsonl(values).as_bytes())
}

/// A number for a message: as Rust writes it, or in exponent form where
/// that would run to many digits (1e308, not 309 of them).
pub fn number(v: f64) -> String {
    if v.is_finite() && v != 0.0 && !(1e-6..1e15).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// The digest by which a file written last names a file written before it.
pub fn digest(bytes: &[u8]) -> String {
    format!("crc32:{:08x}", crc32fast::hash(bytes))
}

/// The digests of the files under `dir` (recursively, temporary files
/// aside) whose relative paths (`/` separators) `keep` accepts, by those
/// paths: what a file written last records of the files written before it.
pub fn manifest(dir: &Path, keep: impl Fn(&str) -> bool) -> Result<std::collections::BTreeMap<String, String>, Error> {
    let mut files = std::collections::BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).map_err(|e| io_err(&d, e))? {
            let path = e.map_err(|e| io_err(&d, e))?.path();
            let meta = std::fs::symlink_metadata(&path).map_err(|e| io_err(&path, e))?;
            if meta.is_dir() {
                stack.push(path);
            } else if meta.is_file() && path.extension().is_none_or(|x| x != "tmp") {
                let rel = path.strip_prefix(dir).unwrap_or(&path);
                let rel: Vec<String> = rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
                let rel = rel.join("/");
                if keep(&rel) {
                    let bytes = std::fs::read(&path).map_err(|e| io_err(&path, e))?;
                    files.insert(rel, digest(&bytes));
                }
            }
        }
    }
    Ok(files)
}

/// Check that every file a manifest (written in `owner`) names under `dir`
/// is there with the digest it was written with.
pub fn check_manifest(
    dir: &Path,
    files: &std::collections::BTreeMap<String, String>,
    owner: &Path,
) -> Result<(), Error> {
    for (rel, want) in files {
        if rel.split('/').any(|c| c == ".." || c.is_empty()) || Path::new(rel).is_absolute() {
            return Err(Error::Invalid(format!(
                "{}: files: {rel:?} is not a path inside {}",
                owner.display(),
                dir.display()
            )));
        }
        let path = dir.join(rel);
        let got = match std::fs::read(&path) {
            Ok(bytes) => digest(&bytes),
            Err(e) => {
                return Err(Error::Invalid(format!(
                    "{}: missing ({e}), though {} was written with it: the run's files are not one set; \
                     run it again",
                    path.display(),
                    owner.display()
                )))
            }
        };
        if got != *want {
            return Err(Error::Invalid(format!(
                "{}: not the file {} was written with (digest {got} against {want}): the run's files are \
                 not one set; run it again",
                path.display(),
                owner.display()
            )));
        }
    }
    Ok(())
}

/// Remove a run's completion mark (the file it writes last) before the run
/// rewrites its folder, saying so: until the new mark is written, the folder
/// reads as unfinished rather than as the earlier run.
pub fn unpublish(mark: &Path) -> Result<(), Error> {
    match std::fs::remove_file(mark) {
        Ok(()) => {
            eprintln!("{}: removed; it is written again when this run ends", mark.display());
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(io_err(mark, e)),
    }
}

/// Read JSON lines, naming the file and line in any error.
pub fn read_jsonl<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    parse_jsonl(&text, path)
}

/// JSON lines read from `path` already, naming it and the line in any error.
pub fn parse_jsonl<T: DeserializeOwned>(text: &str, path: &Path) -> Result<Vec<T>, Error> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| {
            serde_json::from_str(l)
                .map_err(|e| Error::Invalid(format!("{} line {}: not the expected JSON: {e}", path.display(), n + 1)))
        })
        .collect()
}

/// Append values as JSON lines and flush them to disk. For logs whose
/// owner records how many lines are valid (see the search checkpoints).
pub fn append_jsonl<T: Serialize>(path: &Path, values: &[T]) -> Result<(), Error> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    }
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(|e| io_err(path, e))?;
    let mut text = String::new();
    for v in values {
        text.push_str(&serde_json::to_string(v).expect("serializable"));
        text.push('\n');
    }
    f.write_all(text.as_bytes()).map_err(|e| io_err(path, e))?;
    f.sync_all().map_err(|e| io_err(path, e))
}

/// A text field for a CSV row (RFC 4180): quoted, with inner quotes
/// doubled, when it holds a comma, a quote or a line break; as it is
/// otherwise.
pub fn csv_field(s: &str) -> std::borrow::Cow<'_, str> {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\"")).into()
    } else {
        s.into()
    }
}

#[cfg(test)]
mod tests {
    use super::csv_field;

    #[test]
    #[cfg(target_os = "linux")]
    fn a_killed_writers_temporary_file_goes_with_the_next_write() {
        let dir = std::env::temp_dir().join(format!("grainlogic-stale-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A process that has ended.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let target = dir.join("summary.json");
        let stale = dir.join(format!("summary.json.{dead}.tmp"));
        let other = dir.join(format!("samples.jsonl.{dead}.tmp"));
        for f in [&stale, &other] {
            std::fs::write(f, b"partial").unwrap();
        }
        super::write_json(&target, &1).unwrap();
        assert!(!stale.exists(), "the dead writer's file is removed");
        assert!(other.exists(), "another target's file is left to its own writes");
        assert!(target.exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn csv_fields_are_quoted_only_when_they_must_be() {
        assert_eq!(csv_field("paper numerics"), "paper numerics");
        assert_eq!(csv_field("paper numerics, exact list"), "\"paper numerics, exact list\"");
        assert_eq!(csv_field("a \"b\""), "\"a \"\"b\"\"\"");
        assert_eq!(csv_field("two\nlines"), "\"two\nlines\"");
    }
}
