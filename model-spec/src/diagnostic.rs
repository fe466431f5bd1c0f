//! Diagnostics: one located problem in a spec file, and the collection of all of them that a
//! failed parse returns. Rendered rustc-style with `annotate-snippets` (a title, the offending
//! line with a labelled underline, related locations, notes), and in a one-line
//! `file:line:col: error: message` form for editors and logs. Problems found after validation
//! (by a code generator) are [`Located`] in the spec the same way and rendered the same way. A
//! spec that extends another spans several files ([`Sources`]): each diagnostic names the file
//! its problem is in, and a related location in another file is shown in a snippet of its own.

use crate::sources::Sources;
use annotate_snippets::{AnnotationKind, Level, Renderer, Snippet};
use std::borrow::Cow;
use std::fmt;
use std::ops::Range;

/// A secondary location of a diagnostic (e.g. where a duplicated name was first defined).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Related {
    /// The file the location is in (the diagnostic's own file, unless the spec extends another).
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column, in characters.
    pub col: usize,
    pub label: String,
    /// Byte range in the source.
    pub span: Range<usize>,
}

/// One problem in a spec file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostic {
    /// The file as given to the parser.
    pub file: String,
    /// 1-based line of the start of `span`.
    pub line: usize,
    /// 1-based column of the start of `span`, in characters.
    pub col: usize,
    /// One line: what is wrong.
    pub message: String,
    /// A short label under the offending text.
    pub label: String,
    /// Byte range in the source.
    pub span: Range<usize>,
    /// Other locations that explain the problem.
    pub related: Vec<Related>,
    /// Further explanation, one line each (rendered as `= note: ...`).
    pub notes: Vec<String>,
}

impl Diagnostic {
    /// `file:line:col: error: message`.
    pub fn one_line(&self) -> String {
        format!(
            "{}:{}:{}: error: {}",
            self.file, self.line, self.col, self.message
        )
    }

    /// Renders this diagnostic against the source it was found in (plain text, no colour).
    /// Related locations are taken to be in the same source; [`Diagnostics::render`] shows
    /// those in other files of the spec against their own.
    pub fn render(&self, source: &str) -> String {
        self.render_with(&Renderer::plain(), &|_| Some(source))
    }

    /// Renders with ANSI colours, for a terminal.
    pub fn render_styled(&self, source: &str) -> String {
        self.render_with(&Renderer::styled(), &|_| Some(source))
    }

    /// Renders with `text_of` giving each file's text: the primary location and the related
    /// ones in its file in one snippet, each other file's related locations in a snippet of
    /// their own.
    fn render_with<'s>(
        &self,
        renderer: &Renderer,
        text_of: &dyn Fn(&str) -> Option<&'s str>,
    ) -> String {
        let own: Vec<(Range<usize>, usize)> = std::iter::once((self.span.clone(), self.line))
            .chain(
                self.related
                    .iter()
                    .filter(|r| r.file == self.file)
                    .map(|r| (r.span.clone(), r.line)),
            )
            .collect();
        let main = Excerpt::of(text_of(&self.file).unwrap_or(""), &own);
        let mut others: Vec<(&str, Excerpt<'_>, Vec<&Related>)> = Vec::new();
        for r in self.related.iter().filter(|r| r.file != self.file) {
            match others.iter_mut().find(|(f, _, _)| *f == r.file) {
                Some((_, _, rs)) => rs.push(r),
                None => others.push((r.file.as_str(), Excerpt::default(), vec![r])),
            }
        }
        for (file, excerpt, rs) in &mut others {
            let spans: Vec<(Range<usize>, usize)> =
                rs.iter().map(|r| (r.span.clone(), r.line)).collect();
            *excerpt = Excerpt::of(text_of(file).unwrap_or(""), &spans);
        }
        let mut snippet = Snippet::source(main.text.as_ref())
            .line_start(main.line_start)
            .path(self.file.as_str())
            .annotation(
                AnnotationKind::Primary
                    .span(main.spans[0].clone())
                    .label(self.label.as_str()),
            );
        let same_file = self.related.iter().filter(|r| r.file == self.file);
        for (r, span) in same_file.zip(&main.spans[1..]) {
            snippet = snippet.annotation(
                AnnotationKind::Context
                    .span(span.clone())
                    .label(r.label.as_str()),
            );
        }
        let mut group = Level::ERROR
            .primary_title(self.message.as_str())
            .element(snippet);
        for (file, excerpt, rs) in &others {
            let mut snippet = Snippet::source(excerpt.text.as_ref())
                .line_start(excerpt.line_start)
                .path(*file);
            for (r, span) in rs.iter().zip(&excerpt.spans) {
                snippet = snippet.annotation(
                    AnnotationKind::Context
                        .span(span.clone())
                        .label(r.label.as_str()),
                );
            }
            group = group.element(snippet);
        }
        for note in &self.notes {
            group = group.element(Level::NOTE.message(note.as_str()));
        }
        renderer.render(&[group])
    }
}

impl<'s> Excerpt<'s> {
    /// The lines of `source` that `spans` touch: the renderer is handed only those, so that
    /// rendering many diagnostics of a large file stays linear in what is shown.
    /// Each span comes with its 1-based line (already located), so that the excerpt's first
    /// line number is known without counting the newlines before it (which, for every
    /// diagnostic of a large file, made rendering quadratic in the file's size).
    fn of(source: &'s str, located: &[(Range<usize>, usize)]) -> Self {
        let spans: Vec<Range<usize>> = located.iter().map(|(s, _)| clamp(source, s)).collect();
        let first = spans.iter().map(|s| s.start).min().unwrap_or(0);
        let first_line = spans
            .iter()
            .zip(located)
            .min_by_key(|(s, _)| s.start)
            .map_or(1, |(_, (_, line))| *line);
        let last = spans.iter().map(|s| s.end).max().unwrap_or(0);
        let from = source[..first].rfind('\n').map_or(0, |i| i + 1);
        let to = source[last..].find('\n').map_or(source.len(), |i| last + i);
        let (text, shifts) = printable(&source[from..to]);
        // Offsets in the excerpt, moved past the replacements that grew before them.
        let local = |i: usize| {
            let i = i - from;
            i + shifts
                .iter()
                .filter(|(at, _)| *at < i)
                .map(|(_, grew)| grew)
                .sum::<usize>()
        };
        Excerpt {
            text,
            line_start: first_line,
            spans: spans
                .iter()
                .map(|s| local(s.start)..local(s.end.min(to)))
                .collect(),
        }
    }
}

/// The source lines a diagnostic shows, safe to print, and its spans (primary first) in them.
#[derive(Default)]
struct Excerpt<'s> {
    text: Cow<'s, str>,
    line_start: usize,
    spans: Vec<Range<usize>>,
}

/// `lines` as they may be printed: the renderer shows C0 controls as control pictures and the
/// bidirectional embeddings, overrides and isolates as U+FFFD, but prints the other characters
/// free text refuses as they are (C1 controls such as NEL and CSI, which terminals may obey, the
/// marks U+200E, U+200F, U+061C, the line and paragraph separators); those become U+FFFD too.
/// Also returns where a replacement is longer than what it replaced: (offset, bytes added).
fn printable(lines: &str) -> (Cow<'_, str>, Vec<(usize, usize)>) {
    let unsafe_char = |c: char| !c.is_ascii() && crate::text::refusal(c).is_some();
    if !lines.chars().any(unsafe_char) {
        return (Cow::Borrowed(lines), Vec::new());
    }
    let mut out = String::with_capacity(lines.len() + 8);
    let mut shifts = Vec::new();
    for (at, c) in lines.char_indices() {
        if unsafe_char(c) {
            out.push(char::REPLACEMENT_CHARACTER);
            let grew = char::REPLACEMENT_CHARACTER
                .len_utf8()
                .saturating_sub(c.len_utf8());
            if grew > 0 {
                shifts.push((at, grew));
            }
        } else {
            out.push(c);
        }
    }
    (Cow::Owned(out), shifts)
}

impl fmt::Display for Diagnostic {
    /// The one-line form (rendering the snippet needs the source: see [`Diagnostic::render`]).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.one_line())
    }
}

/// Keeps a span inside the source and on character boundaries, so that rendering never panics
/// whatever span a caller built.
fn clamp(source: &str, span: &Range<usize>) -> Range<usize> {
    let fix = |mut i: usize| {
        i = i.min(source.len());
        while !source.is_char_boundary(i) {
            i -= 1;
        }
        i
    };
    let start = fix(span.start);
    let end = fix(span.end.max(span.start));
    start..end
}

/// Every problem found in one spec, in file order (the main file's first, then those of each
/// file it extends), with the source texts so that the whole set can be rendered (`Display`
/// renders every diagnostic).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostics {
    /// The main file, as given to the parser.
    pub file: String,
    /// The main file's text.
    pub source: String,
    pub items: Vec<Diagnostic>,
    /// Every file of the spec (the main one first), which the diagnostics' spans point into.
    pub sources: Sources,
}

impl Diagnostics {
    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    pub fn iter(&self) -> std::slice::Iter<'_, Diagnostic> {
        self.items.iter()
    }

    /// All diagnostics, rustc-style, plain text, separated by blank lines.
    pub fn render(&self) -> String {
        self.render_with(Renderer::plain())
    }

    /// All diagnostics with ANSI colours, for a terminal.
    pub fn render_styled(&self) -> String {
        self.render_with(Renderer::styled())
    }

    fn render_with(&self, renderer: Renderer) -> String {
        let groups: Vec<String> = self
            .items
            .iter()
            .map(|d| {
                d.render_with(&renderer, &|file| {
                    self.sources.file(file).map(|f| f.text.as_str())
                })
            })
            .collect();
        groups.join("\n\n")
    }

    /// One `file:line:col: error: message` line per diagnostic.
    pub fn one_line(&self) -> String {
        let lines: Vec<String> = self.items.iter().map(Diagnostic::one_line).collect();
        lines.join("\n")
    }

    /// A one-line summary: `specs/bad.toml: 3 errors`.
    pub fn summary(&self) -> String {
        let n = self.items.len();
        format!("{}: {n} error{}", self.file, if n == 1 { "" } else { "s" })
    }
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.render())
    }
}

impl std::error::Error for Diagnostics {}

impl<'a> IntoIterator for &'a Diagnostics {
    type Item = &'a Diagnostic;
    type IntoIter = std::slice::Iter<'a, Diagnostic>;
    fn into_iter(self) -> Self::IntoIter {
        self.items.iter()
    }
}

/// A problem located in a spec by byte spans only: what validation finds, and what a consumer
/// finds later (a code generator reporting two names that derive the same Rust identifier, say).
/// [`located_diagnostics`] turns a set of them into [`Diagnostics`] (lines, columns, snippets)
/// exactly as a failed parse does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Located {
    /// Byte range in the spec source (kept inside it, on character boundaries, when rendered).
    pub span: Range<usize>,
    /// One line: what is wrong.
    pub message: String,
    /// A short label under the offending text.
    pub label: String,
    /// Other locations that explain the problem, each with its label.
    pub related: Vec<(Range<usize>, String)>,
    /// Further explanation, one line each.
    pub notes: Vec<String>,
}

impl Located {
    pub fn new(span: Range<usize>, message: impl Into<String>, label: impl Into<String>) -> Self {
        Located {
            span,
            message: message.into(),
            label: label.into(),
            related: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// Adds a secondary location.
    pub fn related(mut self, span: Range<usize>, label: impl Into<String>) -> Self {
        self.related.push((span, label.into()));
        self
    }

    /// Adds a note.
    pub fn note(mut self, note: impl Into<String>) -> Self {
        self.notes.push(note.into());
        self
    }
}

/// What the checks call a [`Located`].
pub(crate) type Problem = Located;

/// Renders `problems` against the spec `source` (named `file`) exactly like validation's
/// diagnostics: in file order, exact duplicates dropped, spans kept inside the source, messages,
/// labels and notes on one line. Spans are byte ranges of `source`, such as
/// [`Linkage::name_span`](crate::Linkage::name_span) gives.
pub fn located_diagnostics(source: &str, file: &str, problems: Vec<Located>) -> Diagnostics {
    Problems(problems).into_diagnostics(&Sources::single(file, source))
}

/// Like [`located_diagnostics`], for a spec of several files: spans in the span space of
/// `sources` (such as [`Linkage::sources`](crate::Linkage::sources) and
/// [`Linkage::name_span`](crate::Linkage::name_span) give), each diagnostic in its own file.
pub fn located_in(sources: &Sources, problems: Vec<Located>) -> Diagnostics {
    Problems(problems).into_diagnostics(sources)
}

/// The collector every check pushes into.
#[derive(Debug, Default)]
pub(crate) struct Problems(pub Vec<Problem>);

impl Problems {
    pub fn push(&mut self, p: Problem) {
        self.0.push(p);
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Locates every problem in its file of `sources`, in file order (stable for problems at
    /// one place), without exact duplicates.
    pub fn into_diagnostics(self, sources: &Sources) -> Diagnostics {
        let indexes: Vec<LineIndex> = sources
            .files()
            .iter()
            .map(|f| LineIndex::new(&f.text))
            .collect();
        let locate = |span: &Range<usize>| -> (String, usize, usize, Range<usize>) {
            let Some((file, local)) = sources.locate(span) else {
                return (String::new(), 1, 1, 0..0);
            };
            let i = sources
                .files()
                .iter()
                .position(|g| g.start == file.start)
                .unwrap_or(0);
            let span = clamp(&file.text, &local);
            let (line, col) = indexes[i].locate(&file.text, span.start);
            (file.name.clone(), line, col, span)
        };
        let mut problems = self.0;
        problems.sort_by_key(|p| (p.span.start, p.span.end));
        let mut items: Vec<Diagnostic> = Vec::with_capacity(problems.len());
        let mut seen: std::collections::HashSet<(usize, usize, String, String)> =
            std::collections::HashSet::new();
        for p in problems {
            if !seen.insert((p.span.start, p.span.end, p.message.clone(), p.label.clone())) {
                continue;
            }
            let (file, line, col, span) = locate(&p.span);
            let related = p
                .related
                .into_iter()
                .map(|(s, label)| {
                    let (file, line, col, span) = locate(&s);
                    Related {
                        file,
                        line,
                        col,
                        label: single_line(&label),
                        span,
                    }
                })
                .collect();
            let d = Diagnostic {
                file,
                line,
                col,
                message: single_line(&p.message),
                label: single_line(&p.label),
                span,
                related,
                notes: p.notes.iter().map(|n| single_line(n)).collect(),
            };
            items.push(d);
        }
        let main = sources.files().first();
        Diagnostics {
            file: main.map(|f| f.name.clone()).unwrap_or_default(),
            source: main.map(|f| f.text.clone()).unwrap_or_default(),
            items,
            sources: sources.clone(),
        }
    }
}

/// Messages quote names and values from the file, which may hold newlines, other control
/// characters or bidirectional controls: escape every character free text refuses (and newline
/// and tab), so that every message stays on one line and reads as written.
fn single_line(s: &str) -> String {
    let escape = |c: char| c.is_control() || crate::text::refusal(c).is_some();
    if !s.chars().any(escape) {
        return s.to_string();
    }
    s.chars()
        .map(|c| {
            if escape(c) {
                c.escape_debug().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

/// Byte offsets of line starts, to turn an offset into a 1-based line and column.
struct LineIndex {
    starts: Vec<usize>,
    /// Whether each line is pure ASCII (its columns are then byte differences).
    ascii: Vec<bool>,
}

impl LineIndex {
    fn new(source: &str) -> Self {
        let mut starts = vec![0];
        starts.extend(source.match_indices('\n').map(|(i, _)| i + 1));
        let ascii = starts
            .iter()
            .enumerate()
            .map(|(i, &s)| {
                let e = starts.get(i + 1).copied().unwrap_or(source.len());
                source.as_bytes()[s..e].is_ascii()
            })
            .collect();
        LineIndex { starts, ascii }
    }

    /// Line and column (1-based, column in characters) of byte `offset`. An offset at the very
    /// end of a file that ends with a newline is reported on the last line, as the renderer
    /// shows it.
    fn locate(&self, source: &str, offset: usize) -> (usize, usize) {
        let mut offset = offset.min(source.len());
        if offset == source.len() && offset > 0 && source.ends_with('\n') {
            offset -= 1;
        }
        let line = match self.starts.binary_search(&offset) {
            Ok(i) => i,
            Err(i) => i - 1,
        };
        let start = self.starts[line];
        let col = if self.ascii[line] {
            offset - start + 1
        } else {
            source[start..offset].chars().count() + 1
        };
        (line + 1, col)
    }
}
