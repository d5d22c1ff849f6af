//! Target profiles: what the generated filter may assume about the microcontroller it runs on.
//!
//! The shipped profiles (`models/targets/*.ron`) are built into the crate, so a firmware's
//! `build.rs` can name a target without the navsynth source tree; a path to a `.ron` file of
//! the same form names a custom one.

use std::path::Path;

use crate::diagnostic::{did_you_mean, Diagnostic, Diagnostics};
use crate::schema::TargetFile;
pub use crate::schema::{FloatType, Fpu, Unroll};
use crate::source::SourceFile;

/// A checked target profile.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// Name (`cortex-m7`).
    pub name: String,
    /// Description.
    pub doc: String,
    /// Rust target triple, or `host`.
    pub rust_target: String,
    /// Float type of the generated code.
    pub float: FloatType,
    /// Hardware floating point.
    pub fpu: Fpu,
    /// Fused multiply-add available for `float`.
    pub fma: bool,
    /// Core clock, MHz.
    pub clock_mhz: f64,
    /// Flash budget, KiB.
    pub flash_kib: u32,
    /// RAM budget, KiB.
    pub ram_kib: u32,
    /// Unroll policy.
    pub unroll: Unroll,
    /// Compact form: scalar covariance downdates held before one pass applies them (>= 1).
    pub held_downdates: usize,
}

/// Default of [`Target::held_downdates`]: two flushes into P for the 32 scalars of a tactical
/// 10 Hz cycle, 16 x 45 x 4 = 2.9 KB of f32 RAM.
pub const DEFAULT_HELD_DOWNDATES: usize = 16;

/// The shipped target profiles, as (file name, text).
const BUILTIN: &[(&str, &str)] = &[
    ("host.ron", include_str!("../../models/targets/host.ron")),
    (
        "host-compact.ron",
        include_str!("../../models/targets/host-compact.ron"),
    ),
    (
        "cortex-m0.ron",
        include_str!("../../models/targets/cortex-m0.ron"),
    ),
    (
        "cortex-m3.ron",
        include_str!("../../models/targets/cortex-m3.ron"),
    ),
    (
        "cortex-m4f.ron",
        include_str!("../../models/targets/cortex-m4f.ron"),
    ),
    (
        "cortex-m7.ron",
        include_str!("../../models/targets/cortex-m7.ron"),
    ),
];

/// Every shipped target profile, in order of increasing capability (host last).
pub fn builtin_targets() -> Vec<Target> {
    let mut v: Vec<Target> = BUILTIN
        .iter()
        .filter_map(|(name, text)| {
            parse_target(&format!("models/targets/{name}"), Path::new(name), text).ok()
        })
        .collect();
    v.sort_by_key(|t| {
        (
            t.name.starts_with("host"),
            t.clock_mhz as u64,
            t.name.clone(),
        )
    });
    v
}

/// A target by shipped name, or by path to a target `.ron` file.
pub fn find_target(name_or_path: &str) -> Result<Target, Diagnostics> {
    if name_or_path.ends_with(".ron") {
        let text = std::fs::read_to_string(name_or_path).map_err(|e| {
            Diagnostic::new(
                "target::unreadable",
                format!("cannot read target file `{name_or_path}`: {e}"),
            )
        })?;
        return parse_target(name_or_path, Path::new(name_or_path), &text);
    }
    let all = builtin_targets();
    if let Some(t) = all.iter().find(|t| t.name == name_or_path) {
        return Ok(t.clone());
    }
    let names: Vec<&str> = all.iter().map(|t| t.name.as_str()).collect();
    let mut d = Diagnostic::new(
        "target::unknown",
        format!("unknown target `{name_or_path}`"),
    )
    .help(format!(
        "known targets: {} (or a path to a target .ron file)",
        names.join(", ")
    ));
    if let Some(m) = did_you_mean(name_or_path, names.iter().copied()) {
        d = d.help(format!(
            "did you mean `{m}`? known targets: {}",
            names.join(", ")
        ));
    }
    Err(d.into())
}

/// Parse and check a target profile.
pub fn parse_target(name: &str, path: &Path, text: &str) -> Result<Target, Diagnostics> {
    let file = SourceFile::new(name, path, text);
    let mut diags = Diagnostics::default();
    let Some(t) = crate::resolve::parse_ron::<TargetFile>(&file, &mut diags) else {
        return Err(diags);
    };
    if !(t.clock_mhz.is_finite() && t.clock_mhz > 0.0) {
        diags.push(
            Diagnostic::new(
                "target::clock",
                format!("clock {} MHz is not positive", t.clock_mhz),
            )
            .at(t.name.loc())
            .help("set clock_mhz to the core clock, e.g. 216.0"),
        );
    }
    if t.float == FloatType::F64 && t.fpu == Fpu::Single {
        // Allowed (soft f64), but worth saying in the profile's doc; not an error.
    }
    if t.fma && t.fpu == Fpu::None {
        diags.push(
            Diagnostic::new("target::fma", "fma: true needs a hardware FPU")
                .at(t.name.loc())
                .help("set fma: false for soft-float targets"),
        );
    }
    if t.held_downdates == Some(0) {
        diags.push(
            Diagnostic::new("target::held_downdates", "held_downdates: 0 holds nothing")
                .at(t.name.loc())
                .help(format!(
                    "set held_downdates to at least 1 (1 applies every scalar update at once; default {DEFAULT_HELD_DOWNDATES})"
                )),
        );
    }
    if !diags.is_empty() {
        return Err(diags);
    }
    Ok(Target {
        name: t.name.value,
        doc: t.doc.map(|d| d.value).unwrap_or_default(),
        rust_target: t.rust_target.value,
        float: t.float,
        fpu: t.fpu,
        fma: t.fma,
        clock_mhz: t.clock_mhz,
        flash_kib: t.flash_kib,
        ram_kib: t.ram_kib,
        unroll: t.unroll,
        held_downdates: t
            .held_downdates
            .map_or(DEFAULT_HELD_DOWNDATES, |k| k as usize),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_targets_parse() {
        let names: Vec<String> = builtin_targets().into_iter().map(|t| t.name).collect();
        assert_eq!(
            names.len(),
            BUILTIN.len(),
            "every shipped target parses: {names:?}"
        );
        for n in ["host", "cortex-m0", "cortex-m3", "cortex-m4f", "cortex-m7"] {
            assert!(names.iter().any(|x| x == n), "{n} missing");
        }
    }

    #[test]
    fn held_downdates_default_and_zero_is_refused() {
        let text = |extra: &str| {
            format!(
                "Target(name: \"t\", rust_target: \"host\", float: F64, fpu: Double, fma: true, clock_mhz: 100.0, flash_kib: 64, ram_kib: 64, unroll: Compact{extra})"
            )
        };
        let t = parse_target("t.ron", Path::new("t.ron"), &text("")).expect("default");
        assert_eq!(t.held_downdates, DEFAULT_HELD_DOWNDATES);
        let t = parse_target("t.ron", Path::new("t.ron"), &text(", held_downdates: 3")).expect("3");
        assert_eq!(t.held_downdates, 3);
        let e =
            parse_target("t.ron", Path::new("t.ron"), &text(", held_downdates: 0")).unwrap_err();
        assert!(e.to_string().contains("held_downdates"), "{e}");
        let m0 = find_target("cortex-m0").expect("shipped");
        assert_eq!(m0.held_downdates, 4);
    }

    #[test]
    fn unknown_target_lists_known_ones() {
        let e = find_target("cortex-m8").unwrap_err();
        let s = e.to_string();
        assert!(s.contains("unknown target `cortex-m8`"), "{s}");
        assert!(s.contains("cortex-m7"), "{s}");
    }
}
