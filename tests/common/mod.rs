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
