//! The XML writer of the MJCF export, over quick-xml's [`Writer`]: nested elements with
//! attributes, comments, two-space indentation. quick-xml escapes every attribute value; what
//! XML forbids even escaped is removed here: control characters (from values and comments)
//! and `--` inside a comment. Well-formed by construction: every element opened here is closed
//! here.

use quick_xml::Writer;
use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, BytesText, Event};

pub struct XmlWriter {
    out: Writer<Vec<u8>>,
    open: Vec<String>,
}

/// `text` without the control characters XML 1.0 forbids even as character references.
fn legal(text: &str) -> String {
    text.chars()
        .filter(|&c| (c as u32) >= 0x20 || matches!(c, '\t' | '\n' | '\r'))
        .collect()
}

fn start<'a>(name: &'a str, attrs: &[(&str, String)]) -> BytesStart<'a> {
    let mut element = BytesStart::new(name);
    for (key, value) in attrs {
        // quick-xml escapes the value (& < > " ').
        element.push_attribute((*key, legal(value).as_str()));
    }
    element
}

impl XmlWriter {
    pub fn new() -> XmlWriter {
        let mut out = Writer::new_with_indent(Vec::new(), b' ', 2);
        // Writing into memory cannot fail: here and below the io::Result is always Ok.
        let _ = out.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None)));
        XmlWriter {
            out,
            open: Vec::new(),
        }
    }

    /// `<name attrs>`; closed by [`XmlWriter::close`].
    pub fn open(&mut self, name: &str, attrs: &[(&str, String)]) {
        let _ = self.out.write_event(Event::Start(start(name, attrs)));
        self.open.push(name.to_string());
    }

    /// `<name attrs/>`.
    pub fn empty(&mut self, name: &str, attrs: &[(&str, String)]) {
        let _ = self.out.write_event(Event::Empty(start(name, attrs)));
    }

    /// Closes the innermost open element.
    pub fn close(&mut self) {
        if let Some(name) = self.open.pop() {
            let _ = self.out.write_event(Event::End(BytesEnd::new(name)));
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
            let _ = self
                .out
                .write_event(Event::Comment(BytesText::from_escaped(format!(" {safe} "))));
        }
    }

    /// The document, with every element still open closed.
    pub fn finish(mut self) -> String {
        while !self.open.is_empty() {
            self.close();
        }
        let mut bytes = self.out.into_inner();
        bytes.push(b'\n');
        // Only &str went in, so the bytes are UTF-8.
        String::from_utf8_lossy(&bytes).into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_comments_are_escaped() {
        let mut w = XmlWriter::new();
        w.open("a", &[("name", "x<&\"'>y\u{1}".into())]);
        w.comment("a -- b --- c -");
        w.empty("b", &[]);
        let s = w.finish();
        assert!(
            s.starts_with("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"),
            "{s}"
        );
        assert!(s.contains("name=\"x&lt;&amp;&quot;&apos;&gt;y\""), "{s}");
        assert!(!s.contains("a -- b"), "{s}");
        assert!(s.contains("\n  <b/>"), "indented: {s}");
        assert!(s.trim_end().ends_with("</a>"), "{s}");
    }
}
