//! A minimal XML writer: nested elements with attributes, escaped text, two-space indentation.
//! Enough for MJCF, and well-formed by construction (every element opened here is closed here,
//! every attribute value is escaped and every comment made safe).

use std::fmt::Write;

#[derive(Debug, Default)]
pub struct XmlWriter {
    out: String,
    open: Vec<String>,
}

/// Escapes text for an attribute value in double quotes (and for element text).
pub fn escape(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for ch in text.chars() {
        match ch {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&apos;"),
            // XML 1.0 forbids most control characters even escaped; drop them.
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => {}
            c => s.push(c),
        }
    }
    s
}

impl XmlWriter {
    pub fn new() -> XmlWriter {
        let mut w = XmlWriter::default();
        w.out
            .push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
        w
    }

    fn indent(&mut self) {
        for _ in 0..self.open.len() {
            self.out.push_str("  ");
        }
    }

    fn tag(&mut self, name: &str, attrs: &[(&str, String)], end: &str) {
        self.indent();
        let _ = write!(self.out, "<{name}");
        for (key, value) in attrs {
            let _ = write!(self.out, " {key}=\"{}\"", escape(value));
        }
        let _ = writeln!(self.out, "{end}");
    }

    /// `<name attrs>`; closed by [`XmlWriter::close`].
    pub fn open(&mut self, name: &str, attrs: &[(&str, String)]) {
        self.tag(name, attrs, ">");
        self.open.push(name.to_string());
    }

    /// `<name attrs/>`.
    pub fn empty(&mut self, name: &str, attrs: &[(&str, String)]) {
        self.tag(name, attrs, "/>");
    }

    /// Closes the innermost open element.
    pub fn close(&mut self) {
        if let Some(name) = self.open.pop() {
            self.indent();
            let _ = writeln!(self.out, "</{name}>");
        }
    }

    /// `<!-- text -->`, one comment per line of `text`. Entities mean nothing inside a
    /// comment, so the text is written as it is, except that XML forbids `--` in a comment: it
    /// is broken up (and control characters dropped). The space before `-->` keeps a trailing
    /// `-` legal.
    pub fn comment(&mut self, text: &str) {
        for line in text.lines() {
            let mut safe: String = line
                .chars()
                .filter(|c| (*c as u32) >= 0x20 || *c == '\t')
                .collect();
            while safe.contains("--") {
                safe = safe.replace("--", "- -");
            }
            self.indent();
            let _ = writeln!(self.out, "<!-- {safe} -->");
        }
    }

    /// The document, with every element still open closed.
    pub fn finish(mut self) -> String {
        while !self.open.is_empty() {
            self.close();
        }
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_comments_are_escaped() {
        let mut w = XmlWriter::new();
        w.open("a", &[("name", "x<&\"'>y".into())]);
        w.comment("a -- b --- c -");
        w.empty("b", &[]);
        let s = w.finish();
        assert!(s.contains("name=\"x&lt;&amp;&quot;&apos;&gt;y\""), "{s}");
        assert!(!s.contains("a -- b"), "{s}");
        assert!(s.trim_end().ends_with("</a>"), "{s}");
    }
}
