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

/// Write values as JSON lines, atomically.
pub fn write_jsonl<T: Serialize>(path: &Path, values: &[T]) -> Result<(), Error> {
    let mut text = String::new();
    for v in values {
        text.push_str(&serde_json::to_string(v).expect("serializable"));
        text.push('\n');
    }
    write_atomic(path, text.as_bytes())
}

/// Read JSON lines, naming the file and line in any error.
pub fn read_jsonl<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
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

/// A whole file's bytes for reading: mapped into memory where the system
/// allows it (no copy of a large recording), read into memory otherwise.
///
/// A mapped file must not be truncated by another process while it is
/// read (the system would stop this process); the recordings this tool
/// reads are only ever written under a temporary name and renamed whole.
pub struct FileBytes {
    #[cfg(unix)]
    map: Option<(*mut libc::c_void, usize)>,
    owned: Vec<u8>,
}

impl FileBytes {
    /// Open `path` and make its bytes readable.
    pub fn open(path: &Path) -> std::io::Result<FileBytes> {
        let file = std::fs::File::open(path)?;
        let len = usize::try_from(file.metadata()?.len()).map_err(std::io::Error::other)?;
        #[cfg(unix)]
        if len > 0 {
            use std::os::fd::AsRawFd;
            // Pages are mapped as they are read: a reader of the signals
            // touches only the chunks it needs.
            // SAFETY: a read-only private mapping of an open file of `len`
            // bytes; the result is checked before use, and the mapping lives
            // until `drop` unmaps it.
            let p = unsafe {
                libc::mmap(std::ptr::null_mut(), len, libc::PROT_READ, libc::MAP_PRIVATE, file.as_raw_fd(), 0)
            };
            if p != libc::MAP_FAILED {
                return Ok(FileBytes { map: Some((p, len)), owned: Vec::new() });
            }
        }
        let mut owned = Vec::with_capacity(len);
        std::io::Read::read_to_end(&mut &file, &mut owned)?;
        Ok(FileBytes {
            #[cfg(unix)]
            map: None,
            owned,
        })
    }

    /// The bytes.
    pub fn bytes(&self) -> &[u8] {
        #[cfg(unix)]
        if let Some((p, len)) = self.map {
            // SAFETY: `p` is a live read-only mapping of `len` bytes (see `open`).
            return unsafe { std::slice::from_raw_parts(p as *const u8, len) };
        }
        &self.owned
    }
}

impl Drop for FileBytes {
    fn drop(&mut self) {
        #[cfg(unix)]
        if let Some((p, len)) = self.map {
            // SAFETY: unmapping the mapping made in `open`, once.
            unsafe { libc::munmap(p, len) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{csv_field, FileBytes};

    #[test]
    fn csv_fields_are_quoted_only_when_they_must_be() {
        assert_eq!(csv_field("paper numerics"), "paper numerics");
        assert_eq!(csv_field("paper numerics, exact list"), "\"paper numerics, exact list\"");
        assert_eq!(csv_field("a \"b\""), "\"a \"\"b\"\"\"");
        assert_eq!(csv_field("two\nlines"), "\"two\nlines\"");
    }

    #[test]
    fn file_bytes_are_the_files_contents() {
        let dir = std::env::temp_dir().join(format!("grainlogic-filebytes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (full, empty) = (dir.join("full"), dir.join("empty"));
        let data: Vec<u8> = (0..100_000u32).map(|i| (i * 7 % 251) as u8).collect();
        std::fs::write(&full, &data).unwrap();
        std::fs::write(&empty, b"").unwrap();
        assert_eq!(FileBytes::open(&full).unwrap().bytes(), &data[..]);
        assert!(FileBytes::open(&empty).unwrap().bytes().is_empty());
        assert!(FileBytes::open(&dir.join("missing")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
