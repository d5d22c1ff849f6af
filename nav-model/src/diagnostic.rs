//! Diagnostics: what is wrong with a model, where (`file:line:col`), and what to do about it.
//!
//! Rendering is miette's; [`Diagnostics::render_plain`] gives a colourless, stable form for
//! snapshot tests and logs.

use std::fmt;

use miette::{GraphicalReportHandler, GraphicalTheme, LabeledSpan, NamedSource, SourceSpan};

use crate::source::Loc;

/// One problem found in a model.
#[derive(Clone, Debug)]
pub struct Diagnostic {
    /// Stable machine-readable code (`model::unknown-symbol`).
    pub code: &'static str,
    /// What is wrong, in one sentence.
    pub message: String,
    /// Where it is (absent only for problems of no file, such as an unreadable top-level path).
    pub loc: Option<Loc>,
    /// Short text under the marked source.
    pub label: Option<String>,
    /// What to do about it.
    pub help: Option<String>,
    /// A second place that matters (the first definition of a duplicate name, ...).
    pub related: Option<(Loc, String)>,
}

impl Diagnostic {
    /// A diagnostic with a code and message.
    pub fn new(code: &'static str, message: impl Into<String>) -> Self {
        Self {
            code,
            message: message.into(),
            loc: None,
            label: None,
            help: None,
            related: None,
        }
    }
    /// Set the location.
    pub fn at(mut self, loc: Option<Loc>) -> Self {
        self.loc = loc;
        self
    }
    /// Set the label.
    pub fn label(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }
    /// Set the help text.
    pub fn help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }
    /// Point at a second place.
    pub fn related(mut self, loc: Option<Loc>, label: impl Into<String>) -> Self {
        if let Some(loc) = loc {
            self.related = Some((loc, label.into()));
        }
        self
    }

    /// `file:line:col: error[code]: message` (help on the next line).
    pub fn one_line(&self) -> String {
        let place = self
            .loc
            .as_ref()
            .map(|l| format!("{}: ", l.display()))
            .unwrap_or_default();
        let mut s = format!("{place}error[{}]: {}", self.code, self.message);
        if let Some(h) = &self.help {
            s.push_str("\n  help: ");
            s.push_str(h);
        }
        s
    }
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let place = self
            .loc
            .as_ref()
            .map(|l| format!("{}: ", l.display()))
            .unwrap_or_default();
        write!(f, "{place}{}", self.message)
    }
}

impl std::error::Error for Diagnostic {}

impl miette::Diagnostic for Diagnostic {
    fn code<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        Some(Box::new(self.code))
    }
    fn help<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        self.help
            .as_ref()
            .map(|h| Box::new(h) as Box<dyn fmt::Display>)
    }
    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        // miette wants a borrowed source; the file text lives as long as the Loc's Arc.
        self.loc
            .as_ref()
            .map(|l| &l.file.text as &dyn miette::SourceCode)
    }
    fn labels(&self) -> Option<Box<dyn Iterator<Item = LabeledSpan> + '_>> {
        let loc = self.loc.as_ref()?;
        let mut labels = vec![LabeledSpan::new_with_span(
            self.label.clone(),
            SourceSpan::from((loc.start, loc.end.saturating_sub(loc.start))),
        )];
        if let Some((rel, text)) = &self.related {
            if std::sync::Arc::ptr_eq(&rel.file, &loc.file) {
                labels.push(LabeledSpan::new_with_span(
                    Some(text.clone()),
                    SourceSpan::from((rel.start, rel.end.saturating_sub(rel.start))),
                ));
            }
        }
        Some(Box::new(labels.into_iter()))
    }
}

/// Every problem found in one load; never empty when returned as an error.
#[derive(Clone, Debug, Default)]
pub struct Diagnostics(pub Vec<Diagnostic>);

impl Diagnostics {
    /// Add one.
    pub fn push(&mut self, d: Diagnostic) {
        // The same problem seen twice (a block reached twice) is reported once.
        let dup = self.0.iter().any(|o| {
            o.code == d.code
                && o.message == d.message
                && o.loc.as_ref().map(|l| (l.start, l.file.name.clone()))
                    == d.loc.as_ref().map(|l| (l.start, l.file.name.clone()))
        });
        if !dup {
            self.0.push(d);
        }
    }
    /// `true` when nothing was found.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    /// Number of problems.
    pub fn len(&self) -> usize {
        self.0.len()
    }
    /// Render with miette, colourless and deterministic (for tests and logs), with
    /// `file:line:col` before each report.
    pub fn render_plain(&self) -> String {
        let handler = GraphicalReportHandler::new_themed(GraphicalTheme::unicode_nocolor())
            .with_width(100)
            .with_links(false);
        self.render_with(&handler)
    }
    /// Render with miette for a terminal (colour when `color`).
    pub fn render(&self, color: bool) -> String {
        let theme = if color {
            GraphicalTheme::unicode()
        } else {
            GraphicalTheme::unicode_nocolor()
        };
        let handler = GraphicalReportHandler::new_themed(theme)
            .with_width(100)
            .with_links(false);
        self.render_with(&handler)
    }
    fn render_with(&self, handler: &GraphicalReportHandler) -> String {
        let mut out = String::new();
        for d in &self.0 {
            if let Some(loc) = &d.loc {
                out.push_str(&format!("error at {}\n", loc.display()));
            } else {
                out.push_str("error\n");
            }
            let src = d
                .loc
                .as_ref()
                .map(|l| NamedSource::new(l.file.name.clone(), l.file.text.clone()));
            let with_name = Named(d, src);
            let _ = handler.render_report(&mut out, &with_name);
            out.push('\n');
        }
        out
    }
}

/// A diagnostic whose source carries the file's name, so miette prints it.
struct Named<'a>(&'a Diagnostic, Option<NamedSource<String>>);

impl fmt::Debug for Named<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.0, f)
    }
}
impl fmt::Display for Named<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0.message)
    }
}
impl std::error::Error for Named<'_> {}
impl miette::Diagnostic for Named<'_> {
    fn code<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        miette::Diagnostic::code(self.0)
    }
    fn help<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        miette::Diagnostic::help(self.0)
    }
    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        self.1.as_ref().map(|s| s as &dyn miette::SourceCode)
    }
    fn labels(&self) -> Option<Box<dyn Iterator<Item = LabeledSpan> + '_>> {
        miette::Diagnostic::labels(self.0)
    }
    fn related<'a>(&'a self) -> Option<Box<dyn Iterator<Item = &'a dyn miette::Diagnostic> + 'a>> {
        None
    }
    fn diagnostic_source(&self) -> Option<&dyn miette::Diagnostic> {
        None
    }
    fn url<'a>(&'a self) -> Option<Box<dyn fmt::Display + 'a>> {
        None
    }
    fn severity(&self) -> Option<miette::Severity> {
        None
    }
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for d in &self.0 {
            writeln!(f, "{}", d.one_line())?;
        }
        Ok(())
    }
}

impl std::error::Error for Diagnostics {}

impl From<Diagnostic> for Diagnostics {
    fn from(d: Diagnostic) -> Self {
        Diagnostics(vec![d])
    }
}

/// The candidate closest to `name`, when close enough to be a likely typo.
pub fn did_you_mean<'a>(
    name: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<String> {
    let mut best: Option<(f64, &str)> = None;
    for c in candidates {
        let score = strsim::jaro_winkler(name, c);
        let better = match best {
            None => true,
            Some((s, b)) => score > s || (score == s && c < b),
        };
        if better {
            best = Some((score, c));
        }
    }
    best.filter(|(s, _)| *s >= 0.8).map(|(_, c)| c.to_string())
}
