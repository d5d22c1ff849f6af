//! Reading model files: RON parsing with positions, the include tree (cycles, missing files,
//! repeat counts), and the names files are shown under in messages.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::diagnostic::{did_you_mean, Diagnostic, Diagnostics};
use crate::resolve::MAX_REPEAT;
use crate::schema::{self, Block};
use crate::source::{with_locator, Loc, SourceFile};

/// Deepest include nesting accepted (a guard against runaway include chains).
const MAX_INCLUDE_DEPTH: usize = 16;

/// RON options every model file is read with.
pub fn ron_options() -> ron::Options {
    ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
}

/// Parse a RON file into `T` (with positions for every [`Text`](crate::source::Text)); a syntax or schema error
/// becomes a diagnostic.
pub fn parse_ron<T: serde::de::DeserializeOwned>(
    file: &Arc<SourceFile>,
    diags: &mut Diagnostics,
) -> Option<T> {
    if file.text.trim().is_empty() {
        diags.push(
            Diagnostic::new("model::empty", format!("`{}` is empty", file.name))
                .at(Some(Loc { file: file.clone(), start: 0, end: 0 }))
                .help("a model file holds `Model(name: ..., includes: [...])`, a block file `Block(name: ..., ...)`"),
        );
        return None;
    }
    let result = with_locator(file, || ron_options().from_str::<T>(&file.text));
    match result {
        Ok(v) => Some(v),
        Err(e) => {
            let start = offset_of(&file.text, e.span.start.line, e.span.start.col);
            let end = offset_of(&file.text, e.span.end.line, e.span.end.col).max(start);
            let (message, help) = explain_ron_error(&e.code);
            let mut d = Diagnostic::new("model::syntax", message).at(Some(Loc {
                file: file.clone(),
                start,
                end,
            }));
            if let Some(h) = help {
                d = d.help(h);
            }
            diags.push(d);
            None
        }
    }
}

fn explain_ron_error(code: &ron::Error) -> (String, Option<String>) {
    use ron::Error as E;
    let msg = code.to_string();
    let help = match code {
        E::NoSuchStructField { expected, .. } => {
            Some(format!("fields allowed here: {}", expected.join(", ")))
        }
        E::MissingStructField { field, .. } => Some(format!("add `{field}: ...`")),
        E::NoSuchEnumVariant { expected, .. } => Some(format!("one of: {}", expected.join(", "))),
        E::Eof => Some("the file ends too early: close every `(`, `[` and `{`".to_string()),
        E::ExpectedStringEnd | E::ExpectedString => {
            Some("expressions and names are strings: \"...\"".into())
        }
        E::UnclosedBlockComment => Some("close the comment with */".into()),
        _ => None,
    };
    (format!("invalid model file: {msg}"), help)
}

/// Byte offset of a 1-based line and column (in characters).
fn offset_of(text: &str, line: usize, col: usize) -> usize {
    let mut off = 0;
    for (i, l) in text.split_inclusive('\n').enumerate() {
        if i + 1 == line {
            let within: usize = l
                .chars()
                .take(col.saturating_sub(1))
                .map(char::len_utf8)
                .sum();
            return off + within;
        }
        off += l.len();
    }
    text.len()
}

/// One included block with the file it came from and its repeat count.
pub(crate) struct LoadedBlock {
    pub(crate) block: Block,
    pub(crate) repeat: u32,
}

#[derive(Default)]
pub(crate) struct Loader {
    pub(crate) blocks: Vec<LoadedBlock>,
    seen: HashSet<PathBuf>,
}

impl Loader {
    pub(crate) fn include(
        &mut self,
        from: &Arc<SourceFile>,
        inc: &schema::Include,
        depth: usize,
        stack: &mut Vec<PathBuf>,
        diags: &mut Diagnostics,
    ) {
        let path = from.dir().join(inc.file.as_str());
        let canonical = path.canonicalize().unwrap_or_else(|_| path.clone());
        if stack.contains(&canonical) {
            let chain: Vec<String> = stack
                .iter()
                .chain(std::iter::once(&canonical))
                .map(|p| {
                    p.file_name()
                        .map(|f| f.to_string_lossy().into_owned())
                        .unwrap_or_default()
                })
                .collect();
            diags.push(
                Diagnostic::new("model::include-cycle", format!("include cycle: {}", chain.join(" -> ")))
                    .at(inc.file.loc())
                    .label("this include closes the cycle")
                    .help("remove one of the includes; a block may be included only by blocks it does not include"),
            );
            return;
        }
        if depth >= MAX_INCLUDE_DEPTH {
            diags.push(
                Diagnostic::new(
                    "model::include-depth",
                    format!("includes nested deeper than {MAX_INCLUDE_DEPTH}"),
                )
                .at(inc.file.loc()),
            );
            return;
        }
        if self.seen.contains(&canonical) {
            // A block reached twice (diamond) is included once, where it was first reached.
            if inc.repeat.is_some() {
                diags.push(
                    Diagnostic::new(
                        "model::include-twice",
                        format!("`{}` is included more than once", inc.file),
                    )
                    .at(inc.file.loc())
                    .help("include a repeated block once, with its repeat count"),
                );
            }
            return;
        }
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(_) => {
                let mut d = Diagnostic::new(
                    "model::missing-include",
                    format!(
                        "included file `{}` not found (looked for {})",
                        inc.file,
                        relative_name(from, inc.file.as_str())
                    ),
                )
                .at(inc.file.loc())
                .label("not found");
                let dir = path.parent().unwrap_or(Path::new("."));
                let wanted = path
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let names: Vec<String> = std::fs::read_dir(dir)
                    .map(|rd| {
                        let mut v: Vec<String> = rd
                            .filter_map(|e| e.ok())
                            .map(|e| e.file_name().to_string_lossy().into_owned())
                            .filter(|n| n.ends_with(".ron"))
                            .collect();
                        v.sort();
                        v
                    })
                    .unwrap_or_default();
                d = match did_you_mean(&wanted, names.iter().map(String::as_str)) {
                    Some(s) => d.help(format!(
                        "did you mean `{s}`? paths are relative to the including file"
                    )),
                    None => d.help("paths are relative to the including file"),
                };
                diags.push(d);
                return;
            }
        };
        let name = relative_name(from, inc.file.as_str());
        let file = SourceFile::new(name, &path, text);
        let Some(block) = parse_ron::<Block>(&file, diags) else {
            return;
        };
        self.seen.insert(canonical.clone());
        stack.push(canonical);
        for sub in &block.includes {
            self.include(&file, sub, depth + 1, stack, diags);
        }
        stack.pop();
        let repeat = match (inc.repeat, &block.slot) {
            (None, _) => 1,
            (Some(n), Some(_)) if (1..=MAX_REPEAT).contains(&n) => n,
            (Some(n), Some(_)) => {
                diags.push(
                    Diagnostic::new(
                        "model::repeat-range",
                        format!("repeat count {n} is out of range"),
                    )
                    .at(inc.file.loc())
                    .help(format!("use 1 ..= {MAX_REPEAT} slots")),
                );
                1
            }
            (Some(n), None) => {
                if n != 1 {
                    diags.push(
                        Diagnostic::new(
                            "model::repeat-not-slot",
                            format!(
                                "block `{}` cannot be repeated: it declares no `slot`",
                                block.name
                            ),
                        )
                        .at(inc.file.loc())
                        .help("remove `repeat`, or add `slot: \"...\"` to the block"),
                    );
                }
                1
            }
        };
        self.blocks.push(LoadedBlock { block, repeat });
    }
}

/// The name an included file is shown under: the including file's folder joined with the
/// include path, kept relative so messages (and snapshots) do not depend on the machine.
pub(crate) fn relative_name(from: &SourceFile, inc: &str) -> String {
    let base = Path::new(&from.name).parent().unwrap_or(Path::new(""));
    let joined = base.join(inc);
    // Fold `a/../b` lexically.
    let mut parts: Vec<String> = vec![];
    for c in joined.components() {
        match c {
            std::path::Component::ParentDir if parts.last().is_some_and(|p| p != "..") => {
                parts.pop();
            }
            std::path::Component::CurDir => {}
            other => parts.push(other.as_os_str().to_string_lossy().into_owned()),
        }
    }
    parts.join("/")
}
