//! The files a spec is read from, and one span space over all of them. A spec that `extends`
//! another is validated as one document whose items come from several files; every span the
//! reader records is an offset in this shared space (the main file first, at offset 0, then
//! each file it extends), so that a diagnostic, a related location or a
//! [`Linkage::name_span`](crate::Linkage::name_span) names its file without any item having to
//! carry one. A spec without `extends` is a single file at offset 0: its spans are plain byte
//! offsets of that file, as they always were.

use std::ops::Range;

/// One file of a spec, and where its text starts in the spec's span space.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceFile {
    /// The file as named in diagnostics (as given, or as resolved from an `extends`).
    pub name: String,
    pub text: String,
    /// Offset of the file's first byte in the span space.
    pub start: usize,
}

impl SourceFile {
    /// One past the file's last byte, in the span space.
    pub fn end(&self) -> usize {
        self.start + self.text.len()
    }
}

/// The files of one spec, the main file first.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Sources {
    files: Vec<SourceFile>,
}

impl Sources {
    /// A spec of one file.
    pub fn single(name: &str, text: &str) -> Self {
        let mut s = Sources::default();
        s.add(name, text);
        s
    }

    /// Appends a file after the last one (one byte apart, so that an offset at the very end of
    /// a file is never the start of the next) and returns its index.
    pub(crate) fn add(&mut self, name: &str, text: &str) -> usize {
        let start = self.files.last().map_or(0, |f| f.end() + 1);
        self.files.push(SourceFile {
            name: name.to_string(),
            text: text.to_string(),
            start,
        });
        self.files.len() - 1
    }

    /// The files, the main one first, then each file it extends in turn.
    pub fn files(&self) -> &[SourceFile] {
        &self.files
    }

    /// The file named `name`.
    pub fn file(&self, name: &str) -> Option<&SourceFile> {
        self.files.iter().find(|f| f.name == name)
    }

    /// The file `span` starts in, and the span as byte offsets of that file, kept inside it (a
    /// span past a file's end, which only a caller's mistake makes, is shown at its end).
    /// `None` only when there are no files.
    pub fn locate(&self, span: &Range<usize>) -> Option<(&SourceFile, Range<usize>)> {
        let f = self
            .files
            .iter()
            .rev()
            .find(|f| f.start <= span.start)
            .or(self.files.first())?;
        let start = span.start.clamp(f.start, f.end()) - f.start;
        let end = span.end.clamp(start + f.start, f.end()) - f.start;
        Some((f, start..end))
    }

    /// File `index`'s text preceded by blanks up to its start, so that a TOML parser reading
    /// it reports offsets in the span space (blank space is nothing in TOML).
    pub(crate) fn padded(&self, index: usize) -> String {
        let f = &self.files[index];
        let mut s = String::with_capacity(f.end());
        s.extend(std::iter::repeat_n(' ', f.start));
        s.push_str(&f.text);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_locate_in_their_file() {
        let mut s = Sources::single("leg.toml", "abc\n");
        let base = s.add("base.toml", "xyz");
        assert_eq!(base, 1);
        assert_eq!(s.files()[1].start, 5);
        let (f, r) = s.locate(&(1..3)).unwrap();
        assert_eq!((f.name.as_str(), r), ("leg.toml", 1..3));
        let (f, r) = s.locate(&(6..20)).unwrap();
        assert_eq!((f.name.as_str(), r), ("base.toml", 1..3));
        // The end of the main file is still the main file.
        assert_eq!(s.locate(&(4..4)).unwrap().0.name, "leg.toml");
        assert_eq!(s.locate(&(9..12)).unwrap().1, 3..3);
        assert!(Sources::default().locate(&(0..0)).is_none());
        assert_eq!(&s.padded(1)[5..], "xyz");
        assert!(s.padded(1)[..5].chars().all(|c| c == ' '));
    }
}
