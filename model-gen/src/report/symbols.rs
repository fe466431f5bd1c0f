//! The symbol table of one rendered report: every symbol the document defines or prints, with
//! what it means. A reader checking a report by hand relies on each symbol meaning one thing
//! (`C_{13}` cannot be cos(Q1 + Q3) in one block and a Coriolis entry in the next), so the
//! table is filled while the document is built (by the notation for every symbol and trig name
//! it prints, and by the document for every left-hand side and hand-written definition) and the
//! tests fail on any symbol recorded with two meanings.

use std::collections::BTreeMap;

/// Symbols (normalised LaTeX) and the meanings recorded for each, with the first place each
/// meaning was recorded.
#[derive(Debug, Clone, Default)]
pub struct SymbolTable {
    entries: BTreeMap<String, BTreeMap<String, String>>,
}

/// A symbol recorded with more than one meaning.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Clash {
    pub symbol: String,
    /// `(meaning, where it was first recorded)`.
    pub meanings: Vec<(String, String)>,
}

impl std::fmt::Display for Clash {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}` means", self.symbol)?;
        for (i, (m, at)) in self.meanings.iter().enumerate() {
            write!(f, "{} {m} ({at})", if i == 0 { "" } else { " and" })?;
        }
        Ok(())
    }
}

/// The spelling-independent form of a symbol: no spaces, single-character subscripts and
/// superscripts braced (`L_1` and `L_{1}` are one symbol), `\left`/`\right` dropped.
pub fn normalise(tex: &str) -> String {
    let s = tex
        .replace("\\left", "")
        .replace("\\right", "")
        .replace(' ', "");
    let mut out = String::new();
    let mut chars = s.chars().peekable();
    while let Some(c) = chars.next() {
        out.push(c);
        if (c == '_' || c == '^')
            && let Some(&n) = chars.peek()
            && n != '{'
            && n != '\\'
        {
            out.push('{');
            out.push(n);
            out.push('}');
            chars.next();
        }
    }
    out
}

impl SymbolTable {
    /// Records that `symbol` means `meaning` (first recorded in `place`).
    pub fn define(&mut self, symbol: &str, meaning: &str, place: &str) {
        let key = normalise(symbol);
        if key.is_empty() {
            return;
        }
        self.entries
            .entry(key)
            .or_default()
            .entry(meaning.to_string())
            .or_insert_with(|| place.to_string());
    }

    /// Every symbol recorded with more than one meaning.
    pub fn clashes(&self) -> Vec<Clash> {
        self.entries
            .iter()
            .filter(|(_, m)| m.len() > 1)
            .map(|(s, m)| Clash {
                symbol: s.clone(),
                meanings: m.iter().map(|(a, b)| (a.clone(), b.clone())).collect(),
            })
            .collect()
    }

    /// The meanings recorded for `symbol`.
    pub fn meanings(&self, symbol: &str) -> Vec<String> {
        self.entries
            .get(&normalise(symbol))
            .map(|m| m.keys().cloned().collect())
            .unwrap_or_default()
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spellings_of_one_symbol_are_one_entry() {
        assert_eq!(normalise("L_1"), "L_{1}");
        assert_eq!(normalise("C_{13}"), "C_{13}");
        assert_eq!(normalise("\\dot Q_1"), "\\dotQ_{1}");
        assert_eq!(normalise("X_e"), normalise("X_{e}"));
    }

    #[test]
    fn two_meanings_are_a_clash() {
        let mut t = SymbolTable::default();
        t.define("C_{13}", "cos(Q1 + Q3)", "section 5");
        t.define("C_13", "cos(Q1 + Q3)", "section 7");
        assert!(t.clashes().is_empty());
        t.define("C_{13}", "Coriolis entry (1, 3)", "section 10");
        let c = t.clashes();
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].symbol, "C_{13}");
        assert!(c[0].to_string().contains("Coriolis"), "{}", c[0]);
    }
}
