//! Every shipped model and block file round-trips: parse -> serialize -> parse gives the same
//! schema value, and the serialized text loads to the same resolved model.

use std::path::Path;

use nav_model::resolve::{parse_ron, ron_options};
use nav_model::schema::{Block, ModelFile, TargetFile};
use nav_model::source::SourceFile;
use nav_model::Diagnostics;

fn models_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
}

fn roundtrip<T>(path: &Path)
where
    T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug,
{
    let text = std::fs::read_to_string(path).unwrap();
    let name = path.display().to_string();
    let mut diags = Diagnostics::default();
    let first: T = parse_ron(&SourceFile::new(&name, path, text), &mut diags)
        .unwrap_or_else(|| panic!("{name}: {}", diags.render_plain()));
    let pretty =
        ron::ser::PrettyConfig::new().extensions(ron::extensions::Extensions::IMPLICIT_SOME);
    let serialized = ron_options().to_string_pretty(&first, pretty).unwrap();
    let second: T = parse_ron(
        &SourceFile::new(&name, path, serialized.clone()),
        &mut diags,
    )
    .unwrap_or_else(|| panic!("{name} re-parse: {}\n{serialized}", diags.render_plain()));
    assert_eq!(first, second, "{name} changed in the round trip");
}

#[test]
fn shipped_files_roundtrip() {
    for m in [
        "tactical.ron",
        "navigation.ron",
        "mems.ron",
        "euroc-mav.ron",
    ] {
        roundtrip::<ModelFile>(&models_dir().join(m));
    }
    let mut blocks = 0;
    for e in std::fs::read_dir(models_dir().join("blocks")).unwrap() {
        roundtrip::<Block>(&e.unwrap().path());
        blocks += 1;
    }
    assert!(blocks >= 4);
    for e in std::fs::read_dir(models_dir().join("targets")).unwrap() {
        roundtrip::<TargetFile>(&e.unwrap().path());
    }
}

/// The serialized model file resolves to the same model as the original.
#[test]
fn serialized_model_resolves_identically() {
    let path = models_dir().join("tactical.ron");
    let original = nav_model::load_model(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let mut diags = Diagnostics::default();
    let file: ModelFile = parse_ron(&SourceFile::new("t", &path, text), &mut diags).unwrap();
    let pretty =
        ron::ser::PrettyConfig::new().extensions(ron::extensions::Extensions::IMPLICIT_SOME);
    let serialized = ron_options().to_string_pretty(&file, pretty).unwrap();
    let again = nav_model::load_model_str("tactical.ron", &path, &serialized).unwrap();
    assert_eq!(
        nav_model::report::summary(&original),
        nav_model::report::summary(&again)
    );
}
