//! Source files and positions: where every string of a model file came from.
//!
//! RON (through serde) gives positions only for syntax errors, yet a model's semantic errors
//! (an unknown symbol inside an expression, a bad unit) must point at `file:line:col` too. Every
//! string field of the schema is therefore a [`Text`]: while a file is deserialised, a
//! `Locator` that has scanned the file's string literals in document order hands each `Text`
//! the position of the literal it was read from. serde visits fields in document order, so the
//! literals and the `Text` values line up; a value that does not match its literal (it cannot
//! happen for well-formed input) simply gets no position.

use std::cell::RefCell;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// One model file's text and name, shared by every position that points into it.
#[derive(Debug)]
pub struct SourceFile {
    /// The path as the user wrote it (or as an include resolved it), for messages.
    pub name: String,
    /// The path used to read the file.
    pub path: PathBuf,
    /// The file's full text.
    pub text: String,
}

impl SourceFile {
    /// Wrap a file's text.
    pub fn new(
        name: impl Into<String>,
        path: impl Into<PathBuf>,
        text: impl Into<String>,
    ) -> Arc<Self> {
        Arc::new(Self {
            name: name.into(),
            path: path.into(),
            text: text.into(),
        })
    }

    /// 1-based line and column (in characters) of a byte offset.
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = floor_char_boundary(&self.text, offset.min(self.text.len()));
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        (line, col)
    }

    /// The folder that relative includes of this file are resolved against.
    pub fn dir(&self) -> &Path {
        self.path.parent().unwrap_or_else(|| Path::new("."))
    }
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// A byte range in a [`SourceFile`].
#[derive(Clone, Debug)]
pub struct Loc {
    /// The file.
    pub file: Arc<SourceFile>,
    /// First byte.
    pub start: usize,
    /// One past the last byte.
    pub end: usize,
}

impl Loc {
    /// `file:line:col` of the start.
    pub fn display(&self) -> String {
        let (l, c) = self.file.line_col(self.start);
        format!("{}:{}:{}", self.file.name, l, c)
    }
}

/// Where the characters of one string literal's *decoded* value stand in the file: decoded byte
/// `i` came from file byte `map[i]` (escapes make the two differ).
#[derive(Clone, Debug)]
struct LiteralPos {
    map: Vec<usize>,
    /// File offset just past the literal's last content byte.
    end: usize,
}

/// A string read from a model file, with the place it was read from.
///
/// Equality and hashing ignore the place, so a model compares equal to its round trip.
#[derive(Clone, Default)]
pub struct Text {
    /// The string's value.
    pub value: String,
    place: Option<(Arc<SourceFile>, Arc<LiteralPos>)>,
}

impl Text {
    /// A string with no place (built in code, not read from a file).
    pub fn new(value: impl Into<String>) -> Self {
        Self {
            value: value.into(),
            place: None,
        }
    }

    /// Another value at the same place (for names derived from this text).
    pub fn with_value(&self, value: impl Into<String>) -> Self {
        Self {
            value: value.into(),
            place: self.place.clone(),
        }
    }

    /// The string.
    pub fn as_str(&self) -> &str {
        &self.value
    }

    /// The location of the whole literal's content, if known.
    pub fn loc(&self) -> Option<Loc> {
        self.sub_loc(0, self.value.len())
    }

    /// The location of bytes `start..end` of the decoded value, if known.
    pub fn sub_loc(&self, start: usize, end: usize) -> Option<Loc> {
        let (file, pos) = self.place.as_ref()?;
        let at = |i: usize| pos.map.get(i).copied().unwrap_or(pos.end);
        let s = at(start.min(self.value.len()));
        let e = if end > start { at(end - 1) + 1 } else { s };
        Some(Loc {
            file: file.clone(),
            start: s,
            end: e.max(s),
        })
    }
}

impl PartialEq for Text {
    fn eq(&self, other: &Self) -> bool {
        self.value == other.value
    }
}
impl Eq for Text {}

impl fmt::Debug for Text {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(&self.value, f)
    }
}

impl fmt::Display for Text {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.value)
    }
}

impl From<&str> for Text {
    fn from(s: &str) -> Self {
        Text::new(s)
    }
}

impl Serialize for Text {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.value)
    }
}

impl<'de> Deserialize<'de> for Text {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let value = String::deserialize(d)?;
        let place = LOCATOR.with(|l| l.borrow_mut().as_mut().and_then(|loc| loc.claim(&value)));
        Ok(Text { value, place })
    }
}

thread_local! {
    static LOCATOR: RefCell<Option<Locator>> = const { RefCell::new(None) };
}

/// The string literals of one file in document order, handed out to [`Text`] values as serde
/// reads them.
struct Locator {
    file: Arc<SourceFile>,
    literals: Vec<(String, Arc<LiteralPos>)>,
    cursor: usize,
}

impl Locator {
    fn claim(&mut self, value: &str) -> Option<(Arc<SourceFile>, Arc<LiteralPos>)> {
        // Normally the very next literal; search a little further to survive any literal that
        // serde skipped.
        let found = self.literals[self.cursor..]
            .iter()
            .position(|(v, _)| v == value)?;
        let idx = self.cursor + found;
        self.cursor = idx + 1;
        Some((self.file.clone(), self.literals[idx].1.clone()))
    }
}

/// Run `f` (a deserialisation of `file`) with positions handed to every [`Text`] it reads.
pub fn with_locator<R>(file: &Arc<SourceFile>, f: impl FnOnce() -> R) -> R {
    let literals = scan_string_literals(&file.text);
    let previous = LOCATOR.with(|l| {
        l.borrow_mut().replace(Locator {
            file: file.clone(),
            literals,
            cursor: 0,
        })
    });
    let result = f();
    LOCATOR.with(|l| *l.borrow_mut() = previous);
    result
}

/// Every string literal of a RON text, decoded, with where each decoded byte stood.
/// Comments (`//`, nested `/* */`) and char literals are skipped; raw strings `r#"..."#` are read.
fn scan_string_literals(text: &str) -> Vec<(String, Arc<LiteralPos>)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if b.get(i + 1) == Some(&b'*') => {
                let mut depth = 1;
                i += 2;
                while i < b.len() && depth > 0 {
                    if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                        depth += 1;
                        i += 2;
                    } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                        depth -= 1;
                        i += 2;
                    } else {
                        i += 1;
                    }
                }
            }
            b'\'' => {
                // char literal: 'x', '\n', '\''
                i += 1;
                if b.get(i) == Some(&b'\\') {
                    i += 2;
                }
                while i < b.len() && b[i] != b'\'' && b[i] != b'\n' {
                    i += 1;
                }
                i += 1;
            }
            b'r' if (i == 0 || !is_ident_byte(b[i - 1]))
                && matches!(b.get(i + 1), Some(b'"') | Some(b'#')) =>
            {
                let mut j = i + 1;
                let mut hashes = 0;
                while b.get(j) == Some(&b'#') {
                    hashes += 1;
                    j += 1;
                }
                if b.get(j) != Some(&b'"') {
                    i += 1;
                    continue;
                }
                let start = j + 1;
                let mut k = start;
                let close =
                    |k: usize| b[k] == b'"' && (1..=hashes).all(|h| b.get(k + h) == Some(&b'#'));
                while k < b.len() && !close(k) {
                    k += 1;
                }
                let content = &text[start..k.min(b.len())];
                let map = (start..start + content.len()).collect();
                out.push((content.to_string(), Arc::new(LiteralPos { map, end: k })));
                i = k + 1 + hashes;
            }
            b'"' => {
                let (value, pos, next) = decode_quoted(text, i + 1);
                out.push((value, Arc::new(pos)));
                i = next;
            }
            c if is_ident_byte(c) => {
                while i < b.len() && is_ident_byte(b[i]) {
                    i += 1;
                }
            }
            _ => i += 1,
        }
    }
    out
}

fn is_ident_byte(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

/// Decode a `"..."` literal whose content starts at `start`; returns the value, the position map
/// and the offset after the closing quote.
fn decode_quoted(text: &str, start: usize) -> (String, LiteralPos, usize) {
    let mut value = String::new();
    let mut map = Vec::new();
    let mut chars = text[start..].char_indices().peekable();
    while let Some((off, c)) = chars.next() {
        let at = start + off;
        match c {
            '"' => return (value, LiteralPos { map, end: at }, at + 1),
            '\\' => {
                let Some((_, e)) = chars.next() else { break };
                let decoded = match e {
                    'n' => Some('\n'),
                    't' => Some('\t'),
                    'r' => Some('\r'),
                    '0' => Some('\0'),
                    '\\' => Some('\\'),
                    '"' => Some('"'),
                    '\'' => Some('\''),
                    'u' => {
                        // \u{XXXX} or \uXXXX
                        let mut hex = String::new();
                        while let Some(&(_, h)) = chars.peek() {
                            if h.is_ascii_hexdigit() || h == '{' {
                                chars.next();
                                if h != '{' {
                                    hex.push(h);
                                }
                            } else if h == '}' {
                                chars.next();
                                break;
                            } else {
                                break;
                            }
                        }
                        u32::from_str_radix(&hex, 16).ok().and_then(char::from_u32)
                    }
                    '\n' => {
                        // line continuation: skip leading whitespace of the next line
                        while chars.peek().is_some_and(|(_, w)| w.is_whitespace()) {
                            chars.next();
                        }
                        None
                    }
                    other => Some(other),
                };
                if let Some(d) = decoded {
                    for _ in 0..d.len_utf8() {
                        map.push(at);
                    }
                    value.push(d);
                }
            }
            other => {
                for k in 0..other.len_utf8() {
                    map.push(at + k);
                }
                value.push(other);
            }
        }
    }
    let end = text.len();
    (value, LiteralPos { map, end }, end)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_in_order_with_positions() {
        let text = "A(x: \"ab\", // \"not\"\n y: r#\"c\"d\"#, /* \"no\" /* \"nested\" */ */ z: \"e\\\"f\", c: 'q')";
        let lits = scan_string_literals(text);
        let values: Vec<_> = lits.iter().map(|(v, _)| v.as_str()).collect();
        assert_eq!(values, ["ab", "c\"d", "e\"f"]);
        let (_, pos) = &lits[2];
        assert_eq!(&text[pos.map[0]..pos.map[0] + 1], "e");
        assert_eq!(&text[pos.map[2]..pos.map[2] + 1], "f");
    }

    #[test]
    fn line_col_counts_chars() {
        let f = SourceFile::new("m.ron", "m.ron", "ab\nπcd");
        assert_eq!(f.line_col(0), (1, 1));
        assert_eq!(f.line_col(3), (2, 1));
        assert_eq!(f.line_col(5), (2, 2));
    }

    #[test]
    fn text_gets_its_place() {
        let f = SourceFile::new("m.ron", "m.ron", "(\"hello\", \"world\")");
        let (a, b): (Text, Text) = with_locator(&f, || ron::from_str(&f.text).unwrap());
        assert_eq!(a.loc().unwrap().start, 2);
        assert_eq!(b.sub_loc(1, 3).unwrap().start, 12);
        assert_eq!(b.sub_loc(1, 3).unwrap().end, 14);
    }
}
