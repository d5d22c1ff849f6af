//! Writing a generated crate to disk all at once: into a temporary directory next to the
//! destination, then renamed into place, so a reader never sees a half-written crate.

use std::fs;
use std::path::{Component, Path, PathBuf};

use crate::{CodegenError, GeneratedCrate};

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CodegenError + '_ {
    move |source| CodegenError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `generated` to `out_dir` (created if needed, replaced if it exists). The files go
/// to a fresh sibling directory first, which is then renamed over `out_dir`; on any error
/// the previous contents of `out_dir` are left as they were.
pub fn write_crate(
    generated: &GeneratedCrate,
    out_dir: impl AsRef<Path>,
) -> Result<(), CodegenError> {
    let out_dir = out_dir.as_ref();
    let parent = match out_dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent).map_err(io(&parent))?;
    let leaf = out_dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "crate".into());
    let staging = parent.join(format!(".{leaf}.navsynth-tmp-{}", std::process::id()));
    if staging.exists() {
        fs::remove_dir_all(&staging).map_err(io(&staging))?;
    }
    let result = (|| {
        for (relative, contents) in &generated.files {
            let path = staging.join(relative);
            if let Some(dir) = path.parent() {
                fs::create_dir_all(dir).map_err(io(dir))?;
            }
            fs::write(&path, contents).map_err(io(&path))?;
        }
        // Move the old crate aside, move the new one in, then delete the old one.
        let old = parent.join(format!(".{leaf}.navsynth-old-{}", std::process::id()));
        let had_old = out_dir.exists();
        if had_old {
            if old.exists() {
                fs::remove_dir_all(&old).map_err(io(&old))?;
            }
            fs::rename(out_dir, &old).map_err(io(out_dir))?;
        }
        if let Err(e) = fs::rename(&staging, out_dir) {
            if had_old {
                // Put the previous crate back; the staging copy is removed below.
                let _ = fs::rename(&old, out_dir);
            }
            return Err(io(out_dir)(e));
        }
        if had_old {
            fs::remove_dir_all(&old).map_err(io(&old))?;
        }
        Ok(())
    })();
    if result.is_err() && staging.exists() {
        let _ = fs::remove_dir_all(&staging);
    }
    result
}

/// `target` relative to the directory `from` (both made absolute against the current
/// directory; `from` need not exist). `None` when no relative path exists (other drive).
pub fn relative_path(from: &Path, target: &Path) -> Option<PathBuf> {
    let absolute = |p: &Path| -> Option<PathBuf> {
        let p = if p.is_absolute() {
            p.to_path_buf()
        } else {
            std::env::current_dir().ok()?.join(p)
        };
        // Canonicalise the longest existing ancestor, keep the rest, and fold `..`.
        let mut existing = p.clone();
        let mut rest = Vec::new();
        while !existing.exists() {
            rest.push(existing.file_name()?.to_os_string());
            existing = existing.parent()?.to_path_buf();
        }
        let mut out = existing.canonicalize().ok()?;
        for part in rest.into_iter().rev() {
            out.push(part);
        }
        let mut folded = PathBuf::new();
        for c in out.components() {
            match c {
                Component::ParentDir => {
                    folded.pop();
                }
                Component::CurDir => {}
                other => folded.push(other),
            }
        }
        Some(folded)
    };
    let from = absolute(from)?;
    let target = absolute(target)?;
    let from_parts: Vec<Component> = from.components().collect();
    let target_parts: Vec<Component> = target.components().collect();
    if from_parts.first() != target_parts.first() {
        return None;
    }
    let common = from_parts
        .iter()
        .zip(&target_parts)
        .take_while(|(a, b)| a == b)
        .count();
    let mut rel = PathBuf::new();
    for _ in common..from_parts.len() {
        rel.push("..");
    }
    for part in &target_parts[common..] {
        rel.push(part);
    }
    if rel.as_os_str().is_empty() {
        rel.push(".");
    }
    Some(rel)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CodeStats;

    fn crate_with(text: &str) -> GeneratedCrate {
        GeneratedCrate {
            name: "demo".into(),
            files: vec![
                (PathBuf::from("Cargo.toml"), format!("# {text}\n")),
                (PathBuf::from("src/lib.rs"), text.into()),
            ],
            stats: CodeStats::default(),
        }
    }

    #[test]
    fn writes_then_replaces_whole_crates() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("nested/demo");
        write_crate(&crate_with("one"), &out).unwrap();
        assert_eq!(fs::read_to_string(out.join("src/lib.rs")).unwrap(), "one");
        fs::write(out.join("stale.txt"), "x").unwrap();
        write_crate(&crate_with("two"), &out).unwrap();
        assert_eq!(fs::read_to_string(out.join("src/lib.rs")).unwrap(), "two");
        assert!(
            !out.join("stale.txt").exists(),
            "the old crate is replaced whole"
        );
        // No staging directories are left behind.
        let leftovers: Vec<_> = fs::read_dir(out.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(leftovers, vec![std::ffi::OsString::from("demo")]);
    }

    #[test]
    fn an_unwritable_place_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        // A regular file where a directory is needed: fails for root too.
        let blocker = dir.path().join("file");
        fs::write(&blocker, "not a directory").unwrap();
        let err = write_crate(&crate_with("x"), blocker.join("out")).unwrap_err();
        let text = err.to_string();
        assert!(matches!(err, CodegenError::Io { .. }), "{text}");
        assert!(
            text.contains("cannot write") && text.contains("file"),
            "{text}"
        );
    }

    #[test]
    fn relative_paths_climb_and_descend() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().canonicalize().unwrap();
        fs::create_dir_all(root.join("ws/nav-runtime")).unwrap();
        let rel = relative_path(
            &root.join("ws/out/tactical-host"),
            &root.join("ws/nav-runtime"),
        )
        .unwrap();
        assert_eq!(rel, PathBuf::from("../../nav-runtime"));
        let rel = relative_path(
            &root.join("ws"),
            &root.join("ws/nav-runtime/../nav-runtime"),
        )
        .unwrap();
        assert_eq!(rel, PathBuf::from("nav-runtime"));
    }
}
