//! Free text: the strings of a spec that are prose rather than names or enumerated words (the
//! model's `description`, a parameter's `unit` and `doc`, a sensor's `kind`). The spec is
//! untrusted input, and its free text reaches generated Rust as string literals and doc
//! comments, and reports and logs as lines, so it must stay text: every control character is
//! refused except newline and tab, and so are the bidirectional controls and the line and
//! paragraph separators. Names need no such check: they are identifiers already.

use crate::diagnostic::{Problem, Problems};
use crate::document::Sp;

/// Why a character is refused in free text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Refusal {
    /// A Unicode control character (`char::is_control`) other than `\n` and `\t`.
    Control,
    /// An explicit bidirectional formatting character.
    Bidi,
    /// U+2028 or U+2029.
    Separator,
}

impl Refusal {
    fn why(self) -> &'static str {
        match self {
            Refusal::Control => {
                "a carriage return or other control character breaks line-based output \
                 (generated code, reports, logs) and can drive the terminal that shows it"
            }
            Refusal::Bidi => {
                "bidirectional controls can make code read differently from what it does \
                 (\"Trojan Source\"), and free text reaches generated code as string literals"
            }
            Refusal::Separator => {
                "line and paragraph separators are line breaks to some editors and languages, \
                 so they break line-based output as a carriage return does"
            }
        }
    }
}

/// Why `c` may not appear in free text, or `None` if it may.
pub(crate) fn refusal(c: char) -> Option<Refusal> {
    match c {
        '\n' | '\t' => None,
        '\u{061C}'
        | '\u{200E}'
        | '\u{200F}'
        | '\u{202A}'..='\u{202E}'
        | '\u{2066}'..='\u{2069}' => Some(Refusal::Bidi),
        '\u{2028}' | '\u{2029}' => Some(Refusal::Separator),
        c if c.is_control() => Some(Refusal::Control),
        _ => None,
    }
}

/// The C0 controls, U+0000 to U+001F, by their usual (Unicode alias) names.
const C0: [&str; 32] = [
    "null",
    "start of heading",
    "start of text",
    "end of text",
    "end of transmission",
    "enquiry",
    "acknowledge",
    "bell",
    "backspace",
    "tab",
    "line feed",
    "line tabulation",
    "form feed",
    "carriage return",
    "shift out",
    "shift in",
    "data link escape",
    "device control one",
    "device control two",
    "device control three",
    "device control four",
    "negative acknowledge",
    "synchronous idle",
    "end of transmission block",
    "cancel",
    "end of medium",
    "substitute",
    "escape",
    "file separator",
    "group separator",
    "record separator",
    "unit separator",
];

/// The C1 controls, U+0080 to U+009F (U+009B, the control sequence introducer, drives
/// terminals as ESC `[` does).
const C1: [&str; 32] = [
    "padding character",
    "high octet preset",
    "break permitted here",
    "no break here",
    "index",
    "next line",
    "start of selected area",
    "end of selected area",
    "character tabulation set",
    "character tabulation with justification",
    "line tabulation set",
    "partial line forward",
    "partial line backward",
    "reverse line feed",
    "single shift two",
    "single shift three",
    "device control string",
    "private use one",
    "private use two",
    "set transmit state",
    "cancel character",
    "message waiting",
    "start of guarded area",
    "end of guarded area",
    "start of string",
    "single graphic character introducer",
    "single character introducer",
    "control sequence introducer",
    "string terminator",
    "operating system command",
    "privacy message",
    "application program command",
];

fn name(c: char) -> &'static str {
    match c as u32 {
        n @ 0..=0x1F => C0[n as usize],
        0x7F => "delete",
        n @ 0x80..=0x9F => C1[(n - 0x80) as usize],
        0x061C => "arabic letter mark",
        0x200E => "left-to-right mark",
        0x200F => "right-to-left mark",
        0x202A => "left-to-right embedding",
        0x202B => "right-to-left embedding",
        0x202C => "pop directional formatting",
        0x202D => "left-to-right override",
        0x202E => "right-to-left override",
        0x2066 => "left-to-right isolate",
        0x2067 => "right-to-left isolate",
        0x2068 => "first strong isolate",
        0x2069 => "pop directional isolate",
        0x2028 => "line separator",
        0x2029 => "paragraph separator",
        _ => "character",
    }
}

/// `U+202E right-to-left override`: the code point and its name, never the character itself
/// (a message quoting it would be subject to it).
pub(crate) fn describe(c: char) -> String {
    format!("U+{:04X} {}", c as u32, name(c))
}

/// Most further refused characters a problem lists; the rest are counted.
const MAX_LISTED: usize = 5;

/// Reports `text` (the value of `key` in `what`, e.g. "parameter `L1`") if it holds a refused
/// character: one problem for the field, at the string value, naming the first such character
/// and its position (1-based, in characters of the text; escapes in the file make byte offsets
/// meaningless), listing the others. Returns whether the text is acceptable.
pub(crate) fn check(text: &Sp<String>, key: &str, what: &str, problems: &mut Problems) -> bool {
    let refused: Vec<(usize, char, Refusal)> = text
        .value
        .chars()
        .enumerate()
        .filter_map(|(i, c)| refusal(c).map(|r| (i + 1, c, r)))
        .collect();
    let Some(&(at, first, _)) = refused.first() else {
        return true;
    };
    let label = match refused.len() {
        1 => "a refused character in this text".to_string(),
        n => format!("{n} refused characters in this text, the first at character {at}"),
    };
    let mut p = Problem::new(
        text.span.clone(),
        format!(
            "`{key}` of {what} contains {} at character {at}",
            describe(first)
        ),
        label,
    );
    let mut seen: Vec<Refusal> = Vec::new();
    for &(_, _, r) in &refused {
        if !seen.contains(&r) {
            seen.push(r);
            p = p.note(r.why());
        }
    }
    if refused.len() > 1 {
        let mut listed: Vec<String> = refused[1..]
            .iter()
            .take(MAX_LISTED)
            .map(|&(i, c, _)| format!("{} (character {i})", describe(c)))
            .collect();
        if refused.len() - 1 > MAX_LISTED {
            listed.push(format!("and {} more", refused.len() - 1 - MAX_LISTED));
        }
        p = p.note(format!("also refused: {}", listed.join(", ")));
    }
    // A multi-line string in a file saved with CRLF line endings keeps the CR of each line.
    if text.value.contains("\r\n") {
        p = p.note("the text has Windows (CRLF) line endings: save the file with LF line endings");
    }
    problems.push(p.note("free text may hold any other character, newlines and tabs included"));
    false
}
