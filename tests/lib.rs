//! End-to-end tests of navsynth: helpers shared by the test files in this folder.

use std::path::PathBuf;

/// The repository root (tests run commands from there, as a user would).
pub fn repo_root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// What one `navsynth` run printed and returned.
pub struct Run {
    /// Exit code.
    pub code: i32,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
}

/// Run the `navsynth` command line in-process from the repository root with `args`.
pub fn navsynth(args: &[&str]) -> Run {
    let (mut out, mut err) = (Vec::new(), Vec::new());
    let _guard = CWD_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let before = std::env::current_dir().ok();
    std::env::set_current_dir(repo_root()).expect("repo root");
    let argv = std::iter::once("navsynth").chain(args.iter().copied());
    let code = navsynth::run(
        argv,
        &mut navsynth::Io {
            out: &mut out,
            err: &mut err,
            color: false,
        },
    );
    if let Some(b) = before {
        let _ = std::env::set_current_dir(b);
    }
    Run {
        code,
        stdout: String::from_utf8_lossy(&out).into_owned(),
        stderr: String::from_utf8_lossy(&err).into_owned(),
    }
}

/// Tests change the process's working directory one at a time.
static CWD_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
