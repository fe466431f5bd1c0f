//! How the report writes symbols and expressions: the engine's LaTeX printer with naming hooks
//! for the paper's notation, and line breaking of long sums.
//!
//! Symbols: `Q1` → Q₁, `Q1_dot` → Q̇₁, `lc3` → L_c3 (the paper's centroid distance), `m3` → m₃,
//! `m_crank` → m with subscript "crank", other names with underscores as upright text. Trig of
//! a sum of coordinates named `Q<digit>` prints as the paper does: cos(Q1 + Q3) is C₁₃ and
//! sin(Q1 + Q3 − Q2 − Q4) is S₁₃₋₂₄; anything else (other coordinate names, coefficients, offsets)
//! falls back to `\cos(\rho_1 + \rho_2)`.
//!
//! The Markdown target avoids what GitHub's Markdown pass mangles inside math before MathJax
//! sees it: backslash-escaped punctuation (`\_`, `\{`, `\,`) and `}_`, which can open an
//! emphasis span. The LaTeX target is plain amsmath.

use super::content::Override;
use super::symbols::SymbolTable;
use crate::sym::{Arena, ExprId, Naming, Node, Style, SymbolId, SymbolKind, latex_symbol};
use std::cell::RefCell;
use std::collections::HashMap;

/// The document an expression is printed for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// GitHub-flavoured Markdown with `$…$` / `$$…$$` math (MathJax).
    Markdown,
    /// A standalone LaTeX document (pdflatex + amsmath).
    Latex,
}

/// Greek letters the engine's `latex_symbol` knows, plus a few more a spec may use.
const GREEK: [&str; 16] = [
    "alpha", "beta", "gamma", "delta", "theta", "phi", "rho", "sigma", "tau", "omega", "lambda",
    "psi", "eta", "mu", "nu", "xi",
];

/// `name` as upright text in math: `\text{thigh_length}` (MathJax keeps the underscore) or
/// `\text{thigh\_length}` (LaTeX).
pub fn text_in_math(name: &str, target: Target) -> String {
    match target {
        Target::Markdown => format!("\\text{{{name}}}"),
        Target::Latex => format!("\\text{{{}}}", name.replace('_', "\\_")),
    }
}

/// How a parameter or coordinate name is written in math.
pub fn name_tex(name: &str, target: Target) -> String {
    // The paper's centroid distances: lc3 → L_{c3}.
    if let Some(rest) = name.strip_prefix("lc")
        && !rest.is_empty()
        && rest.chars().all(|c| c.is_ascii_digit())
    {
        return format!("L_{{c{rest}}}");
    }
    if let Some((head, rest)) = name.split_once('_') {
        let head_tex = if head.len() == 1 && head.chars().all(|c| c.is_ascii_alphabetic()) {
            Some(head.to_string())
        } else if GREEK.contains(&head) {
            Some(format!("\\{head}"))
        } else {
            None
        };
        return match head_tex {
            Some(h) if !rest.is_empty() => format!("{h}_{{{}}}", text_in_math(rest, target)),
            _ => text_in_math(name, target),
        };
    }
    if GREEK.contains(&name) {
        return format!("\\{name}");
    }
    latex_symbol(name)
}

/// The time derivative of a written name: `\dot Q_{1}`, `\ddot\rho_{1}`, `\dot{\text{s_x}}`.
fn dotted(base: &str, accent: &str) -> String {
    if base.starts_with("\\text") {
        format!("\\{accent}{{{base}}}")
    } else if base.starts_with('\\') {
        format!("\\{accent}{base}")
    } else {
        format!("\\{accent} {base}")
    }
}

/// Index digit of a coordinate named `Q<digit>`.
fn q_digit(name: &str) -> Option<char> {
    let mut chars = name.chars();
    match (chars.next(), chars.next(), chars.next()) {
        (Some('Q'), Some(d), None) if d.is_ascii_digit() => Some(d),
        _ => None,
    }
}

/// The paper's name of sin/cos of a sum of `Q<digit>` coordinates with coefficients ±1:
/// `C_{13}`, `S_{13-24}`.
pub fn paper_trig(arena: &Arena, e: ExprId) -> Option<String> {
    paper_trig_meaning(arena, e).map(|(name, _)| name)
}

/// [`paper_trig`] and what the name stands for (`cos(Q1 + Q3)`), for the symbol table.
fn paper_trig_meaning(arena: &Arena, e: ExprId) -> Option<(String, String)> {
    let (letter, arg) = match arena.node(e) {
        Node::Sin(a) => ('S', *a),
        Node::Cos(a) => ('C', *a),
        _ => return None,
    };
    let term = |t: ExprId| -> Option<(bool, char)> {
        let (negative, s) = match arena.node(t) {
            Node::Sym(s) => (false, *s),
            Node::Mul(fs) if fs.len() == 2 => {
                let c = arena.as_number(fs[0])?;
                let s = arena.as_symbol(fs[1])?;
                if c.is_one() {
                    (false, s)
                } else if c.neg().is_one() {
                    (true, s)
                } else {
                    return None;
                }
            }
            _ => return None,
        };
        let sym = arena.symbol(s);
        match sym.kind {
            SymbolKind::Coordinate(_) => q_digit(&sym.name).map(|d| (negative, d)),
            _ => None,
        }
    };
    let terms: Vec<(bool, char)> = match arena.node(arg) {
        Node::Add(ts) => ts.iter().map(|t| term(*t)).collect::<Option<_>>()?,
        _ => vec![term(arg)?],
    };
    let mut plus: Vec<char> = terms.iter().filter(|t| !t.0).map(|t| t.1).collect();
    let mut minus: Vec<char> = terms.iter().filter(|t| t.0).map(|t| t.1).collect();
    plus.sort_unstable();
    minus.sort_unstable();
    if plus.is_empty() {
        return None;
    }
    let mut argument: Vec<String> = plus.iter().map(|d| format!("Q{d}")).collect();
    argument.extend(minus.iter().map(|d| format!("- Q{d}")));
    let meaning = format!(
        "{}({})",
        if letter == 'S' { "sin" } else { "cos" },
        argument.join(" + ").replace("+ -", "-")
    );
    let mut index: String = plus.into_iter().collect();
    if !minus.is_empty() {
        index.push('-');
        index.extend(minus);
    }
    Some((format!("{letter}_{{{index}}}"), meaning))
}

/// The engine orders the factors of a product by printed length: padding a trig name with
/// empty groups (invisible in LaTeX) to 9 characters puts it after short parameter names and
/// before velocities, as the paper writes `L_1 C_1 \dot Q_1`.
fn pad(name: &str) -> String {
    let mut s = name.to_string();
    while s.len() < 9 {
        s.push_str("{}");
    }
    s
}

/// `\text{a_b}` of the Markdown form as LaTeX needs it (`\text{a\_b}`).
pub fn text_for(tex: &str, target: Target) -> String {
    if target == Target::Markdown {
        return tex.to_string();
    }
    let mut out = String::new();
    let mut rest = tex;
    while let Some(i) = rest.find("\\text{") {
        out.push_str(&rest[..i + 6]);
        rest = &rest[i + 6..];
        let j = rest.find('}').unwrap_or(rest.len());
        out.push_str(&rest[..j].replace("\\_", "_").replace('_', "\\_"));
        rest = &rest[j..];
    }
    out.push_str(rest);
    out
}

/// What a symbol of the arena means, for the symbol table.
fn meaning_of(sym: &crate::sym::Symbol) -> String {
    match sym.kind {
        SymbolKind::Coordinate(_) => format!("coordinate {}", sym.name),
        SymbolKind::Velocity(_) => format!("velocity {}", sym.name),
        SymbolKind::Acceleration(_) => format!("acceleration {}", sym.name),
        SymbolKind::Parameter => format!("parameter {}", sym.name),
        SymbolKind::Other => format!("symbol {}", sym.name),
    }
}

/// Printing of one model's expressions for one target. Every symbol and trig name it prints is
/// recorded in its [`SymbolTable`] with what it means.
pub struct Notation<'a> {
    arena: &'a Arena,
    target: Target,
    /// Written form and meaning of each symbol.
    symbols: HashMap<SymbolId, (String, String)>,
    table: RefCell<SymbolTable>,
    /// Where the document is (the section being built), for the table's records.
    place: RefCell<String>,
}

impl<'a> Notation<'a> {
    /// `overrides` names symbols the report introduces (dyad points, IK targets).
    pub fn new(arena: &'a Arena, target: Target, overrides: &HashMap<SymbolId, Override>) -> Self {
        let mut symbols = HashMap::new();
        for (id, sym) in arena.symbols() {
            if let Some(o) = overrides.get(&id) {
                symbols.insert(id, (text_for(&o.tex, target), o.meaning.clone()));
                continue;
            }
            let text = {
                match sym.kind {
                    SymbolKind::Coordinate(_) | SymbolKind::Parameter | SymbolKind::Other => {
                        name_tex(&sym.name, target)
                    }
                    SymbolKind::Velocity(_) => {
                        let base = sym.name.strip_suffix("_dot").unwrap_or(&sym.name);
                        dotted(&name_tex(base, target), "dot")
                    }
                    SymbolKind::Acceleration(_) => {
                        let base = sym.name.strip_suffix("_ddot").unwrap_or(&sym.name);
                        dotted(&name_tex(base, target), "ddot")
                    }
                }
            };
            symbols.insert(id, (text, meaning_of(sym)));
        }
        Notation {
            arena,
            target,
            symbols,
            table: RefCell::new(SymbolTable::default()),
            place: RefCell::new(String::new()),
        }
    }

    /// Records that the printed `symbol` means `meaning`.
    pub fn define(&self, symbol: &str, meaning: &str) {
        let place = self.place.borrow();
        self.table.borrow_mut().define(symbol, meaning, &place);
    }

    /// Sets where the following records come from.
    pub fn set_place(&self, place: &str) {
        *self.place.borrow_mut() = place.to_string();
    }

    /// The symbols printed and defined so far.
    pub fn table(&self) -> SymbolTable {
        self.table.borrow().clone()
    }

    pub fn target(&self) -> Target {
        self.target
    }

    /// The written form of a symbol.
    pub fn symbol(&self, s: SymbolId) -> String {
        match self.symbols.get(&s) {
            Some((text, meaning)) => {
                self.define(text, meaning);
                text.clone()
            }
            None => String::new(),
        }
    }

    /// A trig name of the paper's notation, recorded.
    fn trig(&self, e: ExprId) -> Option<String> {
        let (name, meaning) = paper_trig_meaning(self.arena, e)?;
        self.define(&name, &meaning);
        Some(name)
    }

    /// One-line LaTeX of `e` in the paper's notation.
    pub fn tex(&self, e: ExprId) -> String {
        self.tex_with(e, &HashMap::new())
    }

    /// Like [`Notation::tex`], with some subexpressions printed as names (`\Delta`).
    pub fn tex_with(&self, e: ExprId, names: &HashMap<ExprId, String>) -> String {
        if let Some(name) = self.trig(e) {
            return name;
        }
        let symbol = |s: SymbolId| self.symbols.contains_key(&s).then(|| self.symbol(s));
        let node = |n: ExprId| {
            names
                .get(&n)
                .cloned()
                .or_else(|| self.trig(n).map(|t| pad(&t)))
        };
        let naming = Naming {
            symbol: &symbol,
            node: &node,
        };
        // The padding has done its work (the order of factors): drop it.
        self.arena.print(e, Style::Latex, &naming).replace("{}", "")
    }

    /// Plain text with the symbols' own names (what a computer-algebra system reads).
    pub fn plain(&self, e: ExprId) -> String {
        self.arena.to_plain(e)
    }
}

/// Splits a one-line LaTeX sum into its top-level terms, each with its sign (`"- x"`, `"+ y"`;
/// the first without `"+ "`). Grouping by braces and `\left … \right` is respected.
pub fn top_level_terms(tex: &str) -> Vec<String> {
    let bytes = tex.as_bytes();
    let mut depth: i32 = 0;
    let mut out = Vec::new();
    let mut start = 0;
    let mut i = 0;
    while i < bytes.len() {
        if tex[i..].starts_with("\\begin") {
            depth += 1;
            i += 6;
            continue;
        }
        if tex[i..].starts_with("\\end") {
            depth -= 1;
            i += 4;
            continue;
        }
        // `\left(` and `\right)` count once, with their delimiter.
        if tex[i..].starts_with("\\left") {
            depth += 1;
            i += 6;
            continue;
        }
        if tex[i..].starts_with("\\right") {
            depth -= 1;
            i += 7;
            continue;
        }
        match bytes[i] {
            b'{' | b'(' | b'[' => depth += 1,
            b'}' | b')' | b']' => depth -= 1,
            b' ' if depth == 0
                && i + 2 < bytes.len()
                && (bytes[i + 1] == b'+' || bytes[i + 1] == b'-')
                && bytes[i + 2] == b' ' =>
            {
                out.push(tex[start..i].to_string());
                start = i + 1;
                i += 3;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    out.push(tex[start..].to_string());
    out
}

/// Rough printed width of LaTeX source: letters and digits, not markup.
pub fn visual_width(tex: &str) -> usize {
    let mut width = 0;
    let mut chars = tex.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\\' => {
                let mut name = String::new();
                while let Some(&n) = chars.peek() {
                    if n.is_ascii_alphabetic() {
                        name.push(n);
                        chars.next();
                    } else {
                        break;
                    }
                }
                width += match name.as_str() {
                    "left" | "right" | "bigl" | "bigr" => {
                        chars.next();
                        1
                    }
                    "dot" | "ddot" | "frac" | "text" | "mathrm" | "operatorname" => 0,
                    "quad" => 2,
                    "" => {
                        chars.next();
                        1
                    }
                    _ => 1,
                };
            }
            '{' | '}' | '_' | '^' => {}
            ' ' => width += 1,
            _ => width += 1,
        }
    }
    width
}

/// Splits a term `prefix \left( a + b … \right) suffix` that is too long for one line into
/// pieces at the top-level signs of its first parenthesised group, written with `\bigl(` and
/// `\bigr)` (which, unlike `\left`/`\right`, may sit on different lines).
fn split_group(term: &str) -> Option<Vec<String>> {
    let bytes = term.as_bytes();
    let mut depth: i32 = 0;
    let mut start = None;
    let mut i = 0;
    while i < bytes.len() {
        if term[i..].starts_with("\\left(") {
            if depth == 0 && start.is_none() {
                start = Some(i);
            }
            depth += 1;
            i += 6;
            continue;
        }
        if term[i..].starts_with("\\right)") {
            depth -= 1;
            if depth == 0
                && let Some(s) = start
            {
                let inner = &term[s + 6..i];
                let parts = top_level_terms(inner);
                if parts.len() < 2 {
                    return None;
                }
                let mut out = Vec::new();
                out.push(format!("{}\\bigl({}", &term[..s], parts[0]));
                out.extend(parts[1..parts.len() - 1].iter().cloned());
                out.push(format!(
                    "{}\\bigr){}",
                    parts[parts.len() - 1],
                    &term[i + 7..]
                ));
                return Some(out);
            }
            i += 7;
            continue;
        }
        match bytes[i] {
            b'{' | b'(' | b'[' => depth += 1,
            b'}' | b')' | b']' => depth -= 1,
            _ => {}
        }
        i += 1;
    }
    None
}

/// Breaks a one-line LaTeX expression into lines of about `budget` printed characters at
/// top-level `+`/`-` signs (and inside the first parenthesised group of a term too long by
/// itself). Continuation lines start with their sign.
pub fn break_lines(tex: &str, budget: usize) -> Vec<String> {
    if visual_width(tex) <= budget {
        return vec![tex.to_string()];
    }
    let mut pieces: Vec<String> = Vec::new();
    for term in top_level_terms(tex) {
        match split_group(&term) {
            Some(parts) if visual_width(&term) > budget => pieces.extend(parts),
            _ => pieces.push(term),
        }
    }
    let mut lines: Vec<String> = Vec::new();
    let mut current = String::new();
    for piece in pieces {
        if !current.is_empty() && visual_width(&current) + visual_width(&piece) + 1 > budget {
            lines.push(std::mem::take(&mut current));
        }
        if !current.is_empty() {
            current.push(' ');
        }
        current.push_str(&piece);
    }
    if !current.is_empty() {
        lines.push(current);
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_paper() {
        assert_eq!(name_tex("lc3", Target::Latex), "L_{c3}");
        assert_eq!(name_tex("m3", Target::Latex), "m_{3}");
        assert_eq!(name_tex("J3", Target::Latex), "J_{3}");
        assert_eq!(name_tex("m_crank", Target::Markdown), "m_{\\text{crank}}");
        assert_eq!(
            name_tex("thigh_length", Target::Latex),
            "\\text{thigh\\_length}"
        );
        assert_eq!(
            name_tex("thigh_length", Target::Markdown),
            "\\text{thigh_length}"
        );
        assert_eq!(name_tex("rho1", Target::Latex), "\\rho_{1}");
        assert_eq!(name_tex("phi", Target::Latex), "\\phi");
    }

    #[test]
    fn trig_of_q_sums_prints_like_the_paper() {
        let mut a = Arena::new();
        let q: Vec<ExprId> = (1..=4)
            .map(|i| a.var(&format!("Q{i}"), SymbolKind::Coordinate(i - 1)))
            .collect();
        let s13 = a.add(&[q[0], q[2]]);
        let c13 = a.cos(s13);
        assert_eq!(paper_trig(&a, c13).as_deref(), Some("C_{13}"));
        let n24 = a.add(&[q[1], q[3]]);
        let d = a.sub(s13, n24);
        let s = a.sin(d);
        // sin(Q1 + Q3 − Q2 − Q4), whichever sign the arena keeps.
        let text = Notation::new(&a, Target::Latex, &HashMap::new()).tex(s);
        assert!(text == "S_{13-24}" || text == "-S_{24-13}", "{text}");
        let rho = a.var("rho1", SymbolKind::Coordinate(4));
        let c = a.cos(rho);
        assert_eq!(paper_trig(&a, c), None);
        let two = a.int(2);
        let q2 = a.mul(&[two, q[0]]);
        let c2 = a.cos(q2);
        assert_eq!(paper_trig(&a, c2), None);
    }

    #[test]
    fn long_sums_break_at_top_level_signs() {
        let tex = "a + \\left(b - c\\right) - d + e_{1 - 2}";
        assert_eq!(
            top_level_terms(tex),
            vec!["a", "+ \\left(b - c\\right)", "- d", "+ e_{1 - 2}"]
        );
        let lines = break_lines(tex, 8);
        assert!(lines.len() > 1);
        // The group too long for a line is opened with \bigl( … \bigr) across lines.
        assert_eq!(
            lines.join(" "),
            tex.replace("\\left(", "\\bigl(")
                .replace("\\right)", "\\bigr)")
        );
        assert_eq!(break_lines(tex, 200), vec![tex.to_string()]);
    }
}
