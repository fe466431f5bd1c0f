//! The document of a report: sections of prose, tables and display equations built from a
//! [`Report`] for one [`Target`], and the askama templates that lay them out as Markdown or
//! LaTeX. Prose is written once, in a small markup both targets accept (`code`, `$math$`,
//! plain ASCII text), and converted for LaTeX; every formula is printed from the report's
//! expressions by [`Notation`].

use super::content::{HalfAnglePart, LoopRecipe, Quantity, Report, Side, loop_point};
use super::notation::{Notation, Target, break_lines, name_tex, text_in_math, visual_width};
use super::numeric::{Evaluator, SolveError};
use super::paper;
use super::points::PointName;
use super::svg::{Drawing, draw};
use crate::mechanics::DyadShape;
use crate::sym::ExprId;
use askama::Template;
use model_spec::{AssemblyMode, BodyRef, Expr, Inertia, JointType, Kind, ParamKind};
use std::collections::HashMap;

/// Heading of the Markdown appendix with the plain-text formulas (the tests read it).
pub const PLAIN_TEXT_HEADING: &str = "Plain text of the emitted formulas";

/// Operations of one call of `model_kernel::circle_intersection` (the emitter's op counts stop
/// at the call), from `generated/kernel/src/geometry.rs`: dx, dy and d² (2 sub, 2 mul, 1 add),
/// d = √d², a = (r1² − r2² + d²)/(2d) (2 add, 1 mul, 1 div), h² = r1² − a² (1 mul, 1 sub),
/// h = side·√h² (1 mul), X = C1 + (a D ± h R90 D)/d (4 mul, 4 add, 2 div). The test
/// `report_counts` runs the kernel on a counting number type and checks these.
pub const CIRCLE_INTERSECTION_OPS: crate::sym::OpCounts = crate::sym::OpCounts {
    adds: 10,
    muls: 9,
    divs: 3,
    trig: 0,
    sqrts: 2,
};

/// Operations of one call of `model_kernel::wrap_angle`: 2π (a product of constants, folded by
/// the compiler but counted as the source writes it), (centre + π − angle) / 2π, floored, times
/// 2π, plus the angle (the `floor` itself is not in any column).
pub const WRAP_ANGLE_OPS: crate::sym::OpCounts = crate::sym::OpCounts {
    adds: 3,
    muls: 2,
    divs: 1,
    trig: 0,
    sqrts: 0,
};

/// Printed characters per line of a display equation.
const BUDGET: usize = 78;

/// Longest formula printed (LaTeX source characters); longer ones are replaced by a note.
const MAX_PRINTED: usize = 6000;

/// A piece of a section.
pub enum Block {
    /// A paragraph in the target's syntax.
    Text(String),
    /// Display equations, each already in the target's syntax.
    Equations(Vec<String>),
    Table(Table),
    /// An image (Markdown only).
    Image(Image),
    /// A collapsible block of plain text (Markdown only).
    Plain(Plain),
}

pub struct Table {
    pub head: Vec<String>,
    /// LaTeX column specification.
    pub columns: String,
    pub rows: Vec<Vec<String>>,
}

pub struct Image {
    pub path: String,
    pub alt: String,
}

pub struct Plain {
    pub summary: String,
    pub lines: Vec<String>,
}

pub struct Section {
    pub title: String,
    pub blocks: Vec<Block>,
}

/// A whole report for one target.
pub struct Doc {
    pub target: Target,
    pub header: String,
    pub title: String,
    pub intro: Vec<Block>,
    pub sections: Vec<Section>,
    /// Every symbol the document prints or defines, with its meanings.
    pub symbols: super::symbols::SymbolTable,
}

#[derive(Template)]
#[template(path = "equations.md", escape = "none")]
pub struct MarkdownDocument<'a> {
    pub doc: &'a Doc,
}

#[derive(Template)]
#[template(path = "equations.tex", escape = "none")]
pub struct LatexDocument<'a> {
    pub doc: &'a Doc,
}

/// A number for reading: six significant digits, trailing zeros trimmed.
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return if v.is_finite() {
            "0".into()
        } else {
            format!("{v}")
        };
    }
    let a = v.abs();
    if (1e-4..1e6).contains(&a) {
        let decimals = (5 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.decimals$}");
        let s = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        };
        if s == "-0" { "0".into() } else { s }
    } else {
        format!("{v:.5e}")
    }
}

/// Label of a formula with a generated counterpart, as in the generated API (0-based
/// indices): `mass_matrix[0][2]`, `foot_position[1]`.
pub fn plain_label(report: &Report, q: Quantity) -> Option<String> {
    let task = |t: usize| report.model.linkage.task_points[t].name.to_lowercase();
    Some(match q {
        Quantity::MassMatrix { row, col } => format!("mass_matrix[{row}][{col}]"),
        Quantity::Coriolis { row, col } => format!("coriolis_matrix[{row}][{col}]"),
        Quantity::Gravity { row } => format!("gravity_vector[{row}]"),
        Quantity::KineticEnergy => "kinetic_energy".into(),
        Quantity::PotentialEnergy => "potential_energy".into(),
        Quantity::ClosureResidual { row } => format!("closure_residual[{row}]"),
        Quantity::ClosureJacobian { row, col } => format!("closure_jacobian[{row}][{col}]"),
        Quantity::ClosureBias { row } => format!("closure_bias[{row}]"),
        Quantity::ParallelMeasure { step } => format!("parallel_measures[{step}]"),
        Quantity::TaskPosition { task: t, axis } => format!("{}_position[{axis}]", task(t)),
        Quantity::TaskJacobian { task: t, row, col } => {
            format!("{}_jacobian_tree[{row}][{col}]", task(t))
        }
        Quantity::TaskBias { task: t, row } => format!("{}_bias_tree[{row}]", task(t)),
        Quantity::SerialMeasure { task: t, chain } => {
            format!("{}_serial_measures[{chain}]", task(t))
        }
        _ => return None,
    })
}

/// Converts prose markup (`code`, `$math$`, text) for the target.
fn prose(s: &str, target: Target) -> String {
    match target {
        Target::Markdown => s.to_string(),
        Target::Latex => latex_prose(s),
    }
}

fn latex_escape(s: &str, code: bool) -> String {
    let mut out = String::new();
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\textbackslash{}"),
            '&' | '%' | '#' | '_' | '{' | '}' | '$' => {
                out.push('\\');
                out.push(c);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            '<' if !code => out.push_str("$<$"),
            '>' if !code => out.push_str("$>$"),
            '"' => out.push_str("''"),
            _ => out.push(c),
        }
    }
    out
}

fn latex_prose(s: &str) -> String {
    let mut out = String::new();
    let mut rest = s;
    while !rest.is_empty() {
        if let Some(body) = rest.strip_prefix("**") {
            match body.find("**") {
                Some(j) => {
                    out.push_str("\\textbf{");
                    out.push_str(&latex_prose(&body[..j]));
                    out.push('}');
                    rest = &body[j + 2..];
                }
                None => {
                    out.push_str("**");
                    rest = body;
                }
            }
            continue;
        }
        let next = rest.find(['$', '`', '*']);
        match next {
            None => {
                out.push_str(&latex_escape(rest, false));
                break;
            }
            Some(i) => {
                out.push_str(&latex_escape(&rest[..i], false));
                let delim = &rest[i..i + 1];
                if delim == "*" {
                    if rest[i..].starts_with("**") {
                        rest = &rest[i..];
                    } else {
                        out.push('*');
                        rest = &rest[i + 1..];
                    }
                    continue;
                }
                let body = &rest[i + 1..];
                match body.find(delim) {
                    Some(j) => {
                        if delim == "$" {
                            out.push('$');
                            out.push_str(&body[..j]);
                            out.push('$');
                        } else {
                            out.push_str("\\texttt{");
                            out.push_str(&latex_escape(&body[..j], true));
                            out.push('}');
                        }
                        rest = &body[j + 1..];
                    }
                    None => {
                        out.push_str(&latex_escape(&rest[i..], false));
                        break;
                    }
                }
            }
        }
    }
    out
}

/// One display equation `lhs = rhs` in the target's syntax, long sums broken across lines.
fn display(target: Target, lhs: &str, rhs: &str, tag: Option<&str>) -> String {
    let tag = tag
        .map(|t| format!(" \\qquad \\text{{({t})}}"))
        .unwrap_or_default();
    let lines = break_lines(rhs, BUDGET.saturating_sub(visual_width(lhs)).max(30));
    match target {
        Target::Markdown if lines.len() == 1 => format!("{lhs} = {rhs}{tag}"),
        Target::Markdown => {
            let mut s = format!("\\begin{{aligned}}\n{lhs} &= {}", lines[0]);
            for l in &lines[1..] {
                s.push_str(&format!(" \\\\\n&\\quad {l}"));
            }
            s.push_str(&format!("{tag}\n\\end{{aligned}}"));
            s
        }
        Target::Latex => {
            let mut s = format!("{lhs} &= {}", lines[0]);
            for l in &lines[1..] {
                s.push_str(&format!(" \\\\\n&\\quad {l}"));
            }
            s.push_str(&tag);
            s
        }
    }
}

/// A named point and its symbolic position (for the reference pose).
pub(super) type DrawnPoint<'p> = (&'p PointName, [ExprId; 2]);

/// Builds the document of a report.
pub struct Builder<'r> {
    report: &'r Report,
    pub(super) eval: Evaluator<'r>,
    pub(super) notation: Notation<'r>,
    pub(super) target: Target,
    pub(super) pose: Result<Vec<f64>, SolveError>,
    /// The names of the mechanism's points, written for the target.
    pub(super) points: super::points::Points,
}

impl<'r> Builder<'r> {
    fn new(report: &'r Report, target: Target) -> Builder<'r> {
        let eval = Evaluator::new(report);
        let pose = eval.reference_pose();
        Builder {
            report,
            eval,
            notation: Notation::new(&report.model.arena, target, &report.overrides),
            target,
            pose,
            points: report.points.for_target(target),
        }
    }

    pub(super) fn report(&self) -> &'r Report {
        self.report
    }

    pub(super) fn text(&self, s: &str) -> Block {
        Block::Text(prose(s, self.target))
    }

    /// A table; cells are prose markup, converted here.
    pub(super) fn table(&self, head: &[&str], columns: &str, rows: Vec<Vec<String>>) -> Block {
        let cell = |c: &str| match self.target {
            Target::Markdown => c.replace('|', "\\|"),
            Target::Latex => latex_prose(c),
        };
        Block::Table(Table {
            head: head.iter().map(|h| cell(h)).collect(),
            columns: columns.to_string(),
            rows: rows
                .iter()
                .map(|r| r.iter().map(|c| cell(c)).collect())
                .collect(),
        })
    }

    /// The printed form of a formula.
    pub(super) fn tex(&self, q: Quantity) -> Option<String> {
        self.report.expr(q).map(|e| {
            let t = self.notation.tex(e);
            if t.len() > MAX_PRINTED {
                // Spatial specs keep rotation products factored and shared in the DAG; printed
                // as a tree they swell beyond anything a reviewer can read.
                format!(
                    "\\text{{(not printed: {} characters of LaTeX; see the generated code)}}",
                    t.len()
                )
            } else {
                t
            }
        })
    }

    pub(super) fn is_zero(&self, q: Quantity) -> bool {
        self.report
            .expr(q)
            .is_none_or(|e| self.report.model.arena.is_zero(e))
    }

    pub(super) fn eq(&self, lhs: &str, rhs: &str) -> String {
        display(self.target, lhs, rhs, None)
    }

    pub(super) fn eq_tagged(&self, lhs: &str, rhs: &str, tag: Option<&str>) -> String {
        display(self.target, lhs, rhs, tag)
    }

    /// `lhs = <formula q>`, if the report has it; the left-hand side is recorded in the symbol
    /// table as meaning `q`.
    pub(super) fn eq_of(&self, lhs: &str, q: Quantity) -> Option<String> {
        if let Some(meaning) = self.meaning(q) {
            // `G_{1} = \partial V / \partial Q_{1}` defines G_{1}.
            let symbol = lhs.split(" = ").next().unwrap_or(lhs);
            self.notation.define(symbol, &meaning);
        }
        self.tex(q).map(|rhs| self.eq(lhs, &rhs))
    }

    /// Records a hand-written symbol of the document.
    pub(super) fn define(&self, symbol: &str, meaning: &str) {
        self.notation.define(symbol, meaning);
    }

    /// What the left-hand side of a printed formula of `q` means (`None` when it is not a new
    /// symbol: a coordinate solved for, a distance between named points).
    fn meaning(&self, q: Quantity) -> Option<String> {
        let l = &self.report.model.linkage;
        let axis = |a: usize| Self::axis_name(a);
        let coord = |i: usize| self.report.model.coordinates[i].name.clone();
        Some(match q {
            Quantity::ParameterDefinition { parameter } => {
                format!("parameter {}", l.parameters[parameter].name)
            }
            Quantity::ComPosition { body, axis: a } => {
                format!("{} of the centroid of {}", axis(a), l.bodies[body].name)
            }
            Quantity::ComVelocity { body, axis: a } => format!(
                "velocity along {} of the centroid of {}",
                axis(a),
                l.bodies[body].name
            ),
            Quantity::AngularVelocity { body } => {
                format!("angular velocity of {}", l.bodies[body].name)
            }
            Quantity::KineticEnergy => "kinetic energy".into(),
            Quantity::PotentialEnergy => "potential energy".into(),
            Quantity::KineticEnergyPartial { coordinate } => {
                format!("dK/d{}", coord(coordinate))
            }
            Quantity::MassMatrix { row, col } => format!("mass matrix entry ({row}, {col})"),
            Quantity::Coriolis { row, col } => format!("Coriolis matrix entry ({row}, {col})"),
            Quantity::CoriolisForce { row } => format!("Coriolis force, row {row}"),
            Quantity::Gravity { row } => format!("gravity torque, row {row}"),
            Quantity::ClosurePoint {
                closure,
                side,
                axis: a,
            } => format!(
                "{} of point {} of the cut joint {}",
                axis(a),
                if side == Side::A { "a" } else { "b" },
                l.closures[closure].name
            ),
            Quantity::ClosureResidual { row } => format!("closure residual, row {row}"),
            Quantity::ClosureJacobian { row, col } => {
                format!("closure Jacobian entry ({row}, {col})")
            }
            Quantity::ClosureBias { row } => format!("closure bias, row {row}"),
            Quantity::ParallelMeasure { step } => format!("parallel measure of loop step {step}"),
            Quantity::TaskPosition { task, axis: a } => {
                format!("{} of task point {}", axis(a), l.task_points[task].name)
            }
            Quantity::TaskJacobian { task, row, col } => format!(
                "Jacobian entry ({row}, {col}) of task point {}",
                l.task_points[task].name
            ),
            Quantity::TaskBias { task, row } => {
                format!("bias row {row} of task point {}", l.task_points[task].name)
            }
            Quantity::SerialMeasure { task, chain } => format!(
                "serial measure of chain {chain} of task point {}",
                l.task_points[task].name
            ),
            Quantity::ConstraintLhs { coordinate } => {
                format!("cut-joint forces on the row of {}", coord(coordinate))
            }
            Quantity::ConstraintRhs { coordinate } => {
                format!("tree dynamics on the row of {}", coord(coordinate))
            }
            // Centres are named points (recorded by `point_eq`); radii are distances between
            // them; angles are the coordinates they solve for.
            Quantity::LoopCentre { .. }
            | Quantity::IkCentre { .. }
            | Quantity::LoopRadiusSq { .. }
            | Quantity::IkRadiusSq { .. }
            | Quantity::LoopAngle { .. }
            | Quantity::IkAngle { .. }
            | Quantity::HalfAngle { .. } => return None,
        })
    }

    pub(super) fn coordinate(&self, i: usize) -> String {
        self.notation.symbol(self.report.model.coordinates[i].q)
    }

    /// The wrapping centre of coordinate `i` (the midpoint of its limits), `\bar Q_{3}`.
    fn bar(&self, i: usize) -> String {
        let c = self.coordinate(i);
        let bar = if c.starts_with("\\text") || !c.starts_with('\\') {
            format!("\\bar{{{c}}}")
        } else {
            format!("\\bar{c}")
        };
        self.define(
            &bar,
            &format!(
                "wrapping centre of {}",
                self.report.model.coordinates[i].name
            ),
        );
        bar
    }

    /// The symbol of parameter `name`.
    pub(super) fn param(&self, name: &str) -> String {
        name_tex(name, self.target)
    }

    /// Matrix index pair `ij` (1-based), with a comma when an index has two digits.
    pub(super) fn ij(&self, i: usize, j: usize) -> String {
        if self.report.model.n() >= 10 {
            format!("{},{}", i + 1, j + 1)
        } else {
            format!("{}{}", i + 1, j + 1)
        }
    }

    pub(super) fn value(&self, name: &str) -> f64 {
        self.report.values.get(name).copied().unwrap_or(f64::NAN)
    }

    fn code(&self, s: &str) -> String {
        format!("`{}`", s.replace('`', "'"))
    }

    fn expr_code(&self, e: &Expr) -> String {
        self.code(&e.to_source())
    }

    fn vector_code(&self, v: &[Expr]) -> String {
        let dims = if self.report.model.linkage.kind == Kind::Planar {
            2
        } else {
            3
        };
        let parts: Vec<String> = v.iter().take(dims).map(Expr::to_source).collect();
        self.code(&format!("[{}]", parts.join(", ")))
    }

    fn dims(&self) -> usize {
        if self.report.model.linkage.kind == Kind::Planar {
            2
        } else {
            3
        }
    }

    fn axis_name(axis: usize) -> &'static str {
        ["x", "y", "z"][axis.min(2)]
    }

    fn uses_q_names(&self) -> bool {
        self.report.model.coordinates.iter().any(|c| {
            let b = c.name.as_bytes();
            b.len() == 2 && b[0] == b'Q' && b[1].is_ascii_digit()
        })
    }

    fn angle_text(&self, i: usize, v: f64) -> String {
        if self.report.is_angle(i) {
            format!("{} rad ({} deg)", fmt_num(v), fmt_num(v.to_degrees()))
        } else {
            format!("{} m", fmt_num(v))
        }
    }

    // ----- sections ------------------------------------------------------------------------

    fn intro(&self) -> Vec<Block> {
        let l = &self.report.model.linkage;
        let mut out = vec![self.text(&format!(
            "{} Generated by `model-gen report` from `{}`. Every formula below is printed by the symbolic engine of `model-gen` from the model it derives from the spec: the very expressions the Rust emitter turns into `generated::{}` (API: `docs/generated-api.md`). For reading, the terms of each expression are grouped by their trigonometric and velocity factors, and $|\\kappa|$, $\\sqrt{{\\kappa^{{2}}}}$ and $\\operatorname{{atan2}}(\\kappa \\sin\\vartheta, \\kappa \\cos\\vartheta)$ are reduced to $\\kappa$ and $\\vartheta$ for products $\\kappa$ of parameters the spec declares positive. The test `model-gen/tests/report_formulas.rs` evaluates each printed expression, and parses and evaluates the plain-text forms at the end of the Markdown version, against the generated code at random states.",
            if l.description.is_empty() { String::new() } else { format!("{}.", l.description.trim_end_matches('.')) },
            l.source,
            l.name
        ))];
        let mut notation = String::from(
            "Notation: coordinates in model order (actuated first), matrix indices count them from 1; a dot is a time derivative; ",
        );
        if self.uses_q_names() {
            notation.push_str("as in the paper, $C_{1} = \\cos Q_{1}$, $S_{13} = \\sin(Q_{1} + Q_{3})$ and $S_{13-24} = \\sin(Q_{1} + Q_{3} - Q_{2} - Q_{4})$; ");
        }
        notation.push_str(
            "parameters are written as in the spec (`lc3` is $L_{c3}$, names with underscores upright); $M_{ij}$, $c_{ij}$ and $G_i$ are the entries of the mass matrix $M$, the Coriolis matrix $C$ and the gravity vector $G$; points of the mechanism have the names of the point table of section 1 and of the drawing. Every symbol has one meaning in the whole report (the test `report_symbols` checks it). Units are SI (m, kg, s, rad).",
        );
        out.push(self.text(&notation));
        out.push(self.text(&format!(
            "Refresh this report with `{}` (or, for the committed copies of the shipped knee specs, `UPDATE_REPORTS=1 cargo test -p model-gen --test report_docs`).",
            super::refresh_command(&l.source, &l.name)
        )));
        out
    }

    fn mechanism(&self) -> Section {
        let mut blocks = Vec::new();
        if self.target == Target::Markdown {
            blocks.push(Block::Image(Image {
                path: "mechanism.svg".into(),
                alt: format!("{} at its reference pose", self.report.model.linkage.name),
            }));
        } else {
            blocks.push(self.text(
                "The drawing of the mechanism at this pose is `mechanism.svg`, next to this file.",
            ));
        }
        let how = match &self.pose {
            Ok(_) => "The reference pose: each actuated coordinate at the midpoint of its limits (0 without limits), the passive ones solved by the forward kinematics of the loops (below) in the spec's assembly modes (Newton steps start from the limit midpoints).".to_string(),
            Err(e) => format!("No reference pose: the loops do not close with the actuated coordinates at their limit midpoints ({e}); the drawing shows the tree at the limit midpoints."),
        };
        blocks.push(self.text(&how));
        if let Ok(q) = &self.pose {
            let rows = self
                .report
                .model
                .coordinates
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    vec![
                        format!("${}$", self.coordinate(i)),
                        if c.actuated { "actuated" } else { "passive" }.to_string(),
                        self.angle_text(i, q[i]),
                    ]
                })
                .collect();
            blocks.push(self.table(&["Coordinate", "", "Reference pose"], "lll", rows));
        }
        blocks.extend(self.point_table());
        Section {
            title: "Mechanism and reference pose".into(),
            blocks,
        }
    }

    /// The named points (section 1): what each is and where it is at the reference pose.
    fn point_table(&self) -> Vec<Block> {
        let report = self.report;
        let geometry = &report.geometry;
        let place = |p: [ExprId; 2]| -> String {
            let Ok(q) = &self.pose else {
                return "-".into();
            };
            let zero = vec![0.0; q.len()];
            match self.eval.eval_many(&p, q, &zero, &HashMap::new()) {
                Ok(v) => format!("({}, {})", fmt_num(v[0]), fmt_num(v[1])),
                Err(_) => "-".into(),
            }
        };
        let mut rows: Vec<Vec<String>> = Vec::new();
        let mut seen = Vec::new();
        let named = self
            .points
            .joints
            .iter()
            .zip(geometry.joints.iter().map(|j| j.at))
            .chain(
                self.points
                    .closures
                    .iter()
                    .zip(geometry.cuts.iter().map(|c| c.at)),
            );
        for (name, at) in named {
            if seen.contains(&name.symbol) {
                continue;
            }
            seen.push(name.symbol.clone());
            self.define(&name.symbol, &name.meaning);
            rows.push(vec![
                format!("${}$", name.symbol),
                name.label.clone(),
                name.meaning.clone(),
                place(at),
            ]);
        }
        if rows.is_empty() {
            return vec![];
        }
        vec![
            self.text(&format!(
                "Points: the equations and the drawing name the mechanism's points as below ({}world frame, m).",
                if geometry.projected { "projected onto the x-y plane; " } else { "" }
            )),
            self.table(
                &["Point", "In the drawing", "What", "At the reference pose"],
                "llp{0.45\\textwidth}l",
                rows,
            ),
        ]
    }

    fn parameters(&self) -> Section {
        let l = &self.report.model.linkage;
        let mut rows = Vec::new();
        let mut defs = Vec::new();
        for (i, p) in l.parameters.iter().enumerate() {
            let runtime = self.report.model.parameters[i].runtime;
            let (value, kind) = match &p.kind {
                ParamKind::Fixed { value } => (format!("{value}"), "fixed".to_string()),
                ParamKind::Runtime { default, min, max } => (
                    format!("{default} (default)"),
                    format!("runtime, in [{min}, {max}]"),
                ),
                ParamKind::Derived { expr } => {
                    if let Some(rhs) = self.tex(Quantity::ParameterDefinition { parameter: i }) {
                        defs.push(self.eq(&self.param(&p.name), &rhs));
                    }
                    (
                        format!(
                            "{}{}",
                            fmt_num(self.value(&p.name)),
                            if runtime { " (at the defaults)" } else { "" }
                        ),
                        format!(
                            "derived ({}): {}",
                            if runtime { "runtime" } else { "fixed" },
                            self.expr_code(expr)
                        ),
                    )
                }
            };
            rows.push(vec![
                format!("${}$", self.param(&p.name)),
                self.code(&p.name),
                value,
                p.unit.clone(),
                kind,
                p.doc.clone(),
            ]);
        }
        let mut blocks = vec![
            self.text("Fixed parameters are folded into the generated code as constants; runtime parameters are fields of its `Params` struct, checked against their ranges; derived parameters are expressions of others, computed where they are used."),
            self.table(&["Symbol", "Name", "Value", "Unit", "Kind", "Description"], "llllp{0.15\\textwidth}p{0.26\\textwidth}", rows),
        ];
        if !defs.is_empty() {
            blocks.push(self.text("Derived parameters:"));
            blocks.push(Block::Equations(defs));
        }
        let g: Vec<String> = l
            .gravity
            .iter()
            .take(self.dims())
            .map(Expr::to_source)
            .collect();
        blocks.push(self.text(&format!(
            "Gravity (world frame, m/s^2): {}.",
            self.code(&format!("[{}]", g.join(", ")))
        )));
        Section {
            title: "Parameters".into(),
            blocks,
        }
    }

    fn coordinates(&self) -> Section {
        let model = &self.report.model;
        let l = &model.linkage;
        let all: Vec<String> = (0..model.n()).map(|i| self.coordinate(i)).collect();
        let act: Vec<String> = (0..model.na()).map(|i| self.coordinate(i)).collect();
        let pas: Vec<String> = (model.na()..model.n())
            .map(|i| self.coordinate(i))
            .collect();
        let mut blocks = vec![self.text(&format!(
            "$q = ({})$, actuated $q_a = ({})${}. Mobility: {} coordinates minus {} closure equations = {} actuated.",
            all.join(", "),
            act.join(", "),
            if pas.is_empty() { String::new() } else { format!(", passive $q_p = ({})$", pas.join(", ")) },
            model.n(),
            model.nc(),
            model.na()
        ))];
        let rows = model
            .coordinates
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let j = &l.joints[c.joint];
                let parent = match j.parent {
                    BodyRef::Ground => "ground".to_string(),
                    BodyRef::Body(b) => l.bodies[b].name.clone(),
                };
                vec![
                    format!("{}", i + 1),
                    format!("${}$", self.coordinate(i)),
                    match j.joint_type {
                        JointType::Revolute => "revolute (angle)".to_string(),
                        JointType::Prismatic => "prismatic (slide)".to_string(),
                    },
                    format!("{parent} to {}", l.bodies[j.child].name),
                    if c.actuated { "yes" } else { "no" }.into(),
                    j.limits
                        .map(|(a, b)| format!("[{}, {}]", fmt_num(a), fmt_num(b)))
                        .unwrap_or_else(|| "none".into()),
                ]
            })
            .collect();
        blocks.push(self.table(
            &[
                "Index",
                "Coordinate",
                "Joint",
                "Parent to child",
                "Actuated",
                "Limits",
            ],
            "llllll",
            rows,
        ));
        Section {
            title: "Coordinates".into(),
            blocks,
        }
    }

    fn tree(&self) -> Section {
        let l = &self.report.model.linkage;
        let planar = l.kind == Kind::Planar;
        let joint_rows = l
            .joints
            .iter()
            .map(|j| {
                let parent = match j.parent {
                    BodyRef::Ground => "ground".to_string(),
                    BodyRef::Body(b) => l.bodies[b].name.clone(),
                };
                let rotation = if planar {
                    self.expr_code(&j.rotation[2])
                } else {
                    self.vector_code(&j.rotation)
                };
                vec![
                    self.code(&j.name),
                    format!("{parent} to {}", l.bodies[j.child].name),
                    self.vector_code(&j.origin),
                    rotation,
                    self.code(&format!(
                        "[{}]",
                        j.axis
                            .iter()
                            .map(|v| fmt_num(*v))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )),
                ]
            })
            .collect();
        let body_rows = l
            .bodies
            .iter()
            .enumerate()
            .map(|(b, body)| {
                let inertia = match &body.inertia {
                    Inertia::Planar(e) => self.expr_code(e),
                    Inertia::Full(v) => self.vector_code(v),
                };
                let points: Vec<String> = body
                    .points
                    .iter()
                    .map(|(n, p)| format!("{} at {}", self.code(n), self.vector_code(p)))
                    .collect();
                vec![
                    format!("{}", b + 1),
                    self.code(&body.name),
                    self.expr_code(&body.mass),
                    self.vector_code(&body.com),
                    inertia,
                    if points.is_empty() {
                        "none".into()
                    } else {
                        points.join(", ")
                    },
                ]
            })
            .collect();
        let mut blocks = vec![
            self.text(&format!(
                "Each joint's frame is its parent's frame translated by the origin and turned by the fixed rotation{}; the joint's coordinate then turns (revolute) or slides (prismatic) the child's frame about or along the axis. Expressions are the spec's own.",
                if planar { " (about z)" } else { " (roll-pitch-yaw)" }
            )),
            self.table(&["Joint", "Parent to child", "Origin", "Rotation", "Axis"], "lllll", joint_rows),
            self.text("Bodies (inertia about the centroid, in the body frame; the index $b$ numbers the centroid quantities of the centroid section):"),
            self.table(&["b", "Body", "Mass", "Centroid", "Inertia", "Points"], "lllllp{0.3\\textwidth}", body_rows),
        ];
        if l.closures.is_empty() {
            blocks.push(self.text("No cut joints: the mechanism is a tree."));
        } else {
            let all_rows = &self.report.model.closures.rows;
            let rows = l
                .closures
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    let end = |p: &model_spec::BodyPoint| match &p.point {
                        Some(n) => self.code(&format!("{}.{n}", l.bodies[p.body].name)),
                        None => format!(
                            "{} at {}",
                            self.code(&l.bodies[p.body].name),
                            self.vector_code(&p.position)
                        ),
                    };
                    vec![
                        self.code(&c.name),
                        end(&c.a),
                        end(&c.b),
                        match all_rows[k].len() {
                            0 => "none (all dependent)".to_string(),
                            1 => format!("{}", all_rows[k].start + 1),
                            _ => format!("{}..{}", all_rows[k].start + 1, all_rows[k].end),
                        },
                        mode_word(c.assembly_mode).into(),
                    ]
                })
                .collect();
            let kinds = if l
                .closures
                .iter()
                .all(|c| c.joint == model_spec::CutJoint::Pin)
            {
                String::new()
            } else {
                let each: Vec<String> = l
                    .closures
                    .iter()
                    .map(|c| format!("{} is a {}", self.code(&c.name), c.joint.word(l.kind)))
                    .collect();
                format!(
                    " (except where a slot keeps point a on a line of body b, or a revolute also keeps their axes parallel: {})",
                    each.join(", ")
                )
            };
            blocks.push(self.text(&format!(
                "Cut joints: each pins point a to point b ({} in the plane, {} in space){kinds}, so the tree above plus the cuts is the mechanism. The assembly mode is the sign of the determinant of the loop's passive block of $\\Phi_q$ (see the singularity measures) in the configuration to use; the forward kinematics section says what it means for the mechanism (which side of which line the solved point lies on, and how far at the reference pose).",
                "a revolute pin", "a ball joint"
            )));
            blocks.push(self.table(
                &[
                    "Cut joint",
                    "Point a",
                    "Point b",
                    "Rows of Phi",
                    "Assembly mode",
                ],
                "lllll",
                rows,
            ));
        }
        Section {
            title: "Kinematic tree and cut joints".into(),
            blocks,
        }
    }

    /// The world position of point a or b of cut joint `k` (one axis, or the vector): `p_{a}`,
    /// `p_{b,x}`, with the cut joint's number `p_{a}^{(2)}` when there are several.
    pub(super) fn closure_point(&self, k: usize, side: Side, axis: Option<usize>) -> String {
        let end = if side == Side::A { "a" } else { "b" };
        let sub = match axis {
            Some(a) => format!("{end},{}", Self::axis_name(a)),
            None => end.to_string(),
        };
        let symbol = if self.report.model.linkage.closures.len() > 1 {
            format!("p_{{{sub}}}^{{({})}}", k + 1)
        } else {
            format!("p_{{{sub}}}")
        };
        if axis.is_none() {
            self.define(
                &symbol,
                &format!(
                    "point {end} of the cut joint {}",
                    self.report.model.linkage.closures[k].name
                ),
            );
        }
        symbol
    }

    fn vector_eq(&self, lhs: &str, qs: &[Quantity]) -> Option<String> {
        let parts: Option<Vec<String>> = qs.iter().map(|q| self.tex(*q)).collect();
        let parts = parts?;
        let width: usize = parts.iter().map(|p| visual_width(p)).sum();
        if width > BUDGET {
            return None;
        }
        Some(self.eq(lhs, &format!("\\left({}\\right)", parts.join(", "))))
    }

    fn closures(&self) -> Option<Section> {
        let model = &self.report.model;
        let l = &model.linkage;
        if l.closures.is_empty() {
            return None;
        }
        let dims = self.dims();
        let intro = if l
            .closures
            .iter()
            .all(|c| c.joint == model_spec::CutJoint::Pin)
        {
            "For each cut joint, $\\Phi = p_a - p_b = 0$ with $p_a$, $p_b$ the world positions of its two points through the tree; the equations of all cut joints are stacked in spec order."
        } else {
            "For each cut joint, $\\Phi = 0$ with $p_a$, $p_b$ the world positions of its two points through the tree and $R_a$, $R_b$ their bodies' world rotations: a pin or ball $\\Phi = p_a - p_b$; a slot $\\Phi = (R_b n) \\cdot (p_a - p_b)$, $n$ the slot's direction turned by +90° in body b's frame; a revolute $p_a - p_b$, then $(R_a u_a) \\cdot (R_b e_1)$ and $(R_a u_a) \\cdot (R_b e_2)$, $e_1$, $e_2$ perpendicular to b's axis $u_b$ (docs/spec-format.md, \"Cut joints\"). The equations of all cut joints are stacked in spec order."
        };
        let mut blocks = vec![self.text(intro)];
        let knee = paper::is_paper_device(self.report);
        for (k, c) in l.closures.iter().enumerate() {
            let mut eqs = Vec::new();
            for side in [Side::A, Side::B] {
                let qs: Vec<Quantity> = (0..dims)
                    .map(|axis| Quantity::ClosurePoint {
                        closure: k,
                        side,
                        axis,
                    })
                    .collect();
                let lhs = self.closure_point(k, side, None);
                match self.vector_eq(&lhs, &qs) {
                    Some(e) => eqs.push(e),
                    None => {
                        for (axis, q) in qs.iter().enumerate() {
                            if let Some(e) =
                                self.eq_of(&self.closure_point(k, side, Some(axis)), *q)
                            {
                                eqs.push(e);
                            }
                        }
                    }
                }
            }
            for r in model.closures.rows[k].clone() {
                // The foot loop of the paper's device is its Eqs. 4-5.
                let tag = match r {
                    0 if knee => Some("paper Eq. 4"),
                    1 if knee => Some("paper Eq. 5"),
                    _ => None,
                };
                if let Some(rhs) = self.tex(Quantity::ClosureResidual { row: r }) {
                    eqs.push(self.eq_tagged(&format!("\\Phi_{{{}}}", r + 1), &rhs, tag));
                }
            }
            let fmt = |v: &[f64]| {
                let parts: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
                format!("({})", parts.join(", "))
            };
            let label = match &c.joint {
                model_spec::CutJoint::Pin => format!("Cut joint `{}`:", c.name),
                model_spec::CutJoint::Slot { axis } => format!(
                    "Cut joint `{}`, a slot along {} in the frame of `{}`:",
                    c.name,
                    fmt(&axis[..2]),
                    l.bodies[c.b.body].name
                ),
                model_spec::CutJoint::Revolute {
                    axis_a,
                    axis_b,
                    normals_b,
                } => format!(
                    "Cut joint `{}`, a revolute: $u_a$ = {} in `{}`, $u_b$ = {}, $e_1$ = {}, $e_2$ = {} in `{}`:",
                    c.name,
                    fmt(axis_a),
                    l.bodies[c.a.body].name,
                    fmt(axis_b),
                    fmt(&normals_b[0]),
                    fmt(&normals_b[1]),
                    l.bodies[c.b.body].name
                ),
            };
            blocks.push(self.text(&label));
            blocks.push(Block::Equations(eqs));
        }
        let na = model.na();
        blocks.push(self.text(&format!(
            "The constraint Jacobian $\\Phi_q = \\partial\\Phi/\\partial q = [\\Phi_a \\quad \\Phi_p]$: its first {na} columns ($\\Phi_a$) belong to the actuated coordinates, the others ($\\Phi_p$) to the passive ones. Its non-zero entries:"
        )));
        let mut eqs = Vec::new();
        for r in 0..model.nc() {
            for c in 0..model.n() {
                let q = Quantity::ClosureJacobian { row: r, col: c };
                if !self.is_zero(q)
                    && let Some(e) = self.eq_of(
                        &format!(
                            "\\frac{{\\partial \\Phi_{{{}}}}}{{\\partial {}}}",
                            r + 1,
                            self.coordinate(c)
                        ),
                        q,
                    )
                {
                    eqs.push(e);
                }
            }
        }
        blocks.push(Block::Equations(eqs));
        blocks.push(self.text("The bias of the acceleration-level constraint $\\Phi_q \\ddot q + \\dot\\Phi_q \\dot q = 0$:"));
        let eqs = (0..model.nc())
            .filter_map(|r| {
                self.eq_of(
                    &format!("(\\dot\\Phi_q \\dot q)_{{{}}}", r + 1),
                    Quantity::ClosureBias { row: r },
                )
            })
            .collect();
        blocks.push(Block::Equations(eqs));
        Some(Section {
            title: "Loop closures".into(),
            blocks,
        })
    }

    /// The circle intersection, written once with formal centres, radii and result (the steps
    /// and chains below say which named points they stand for).
    fn recipe_equations(&self) -> Vec<String> {
        for (symbol, meaning) in [
            ("O_{1}", "first centre of the circle intersection (formal)"),
            ("O_{2}", "second centre of the circle intersection (formal)"),
            ("r_{1}", "first radius of the circle intersection (formal)"),
            ("r_{2}", "second radius of the circle intersection (formal)"),
            (
                "d_{12}",
                "distance between the centres of the circle intersection",
            ),
            (
                "\\ell",
                "distance along O1 -> O2 to the foot of X in the circle intersection",
            ),
            (
                "h",
                "signed distance of X from the line O1 -> O2 in the circle intersection",
            ),
            ("\\sigma", "branch sign of the circle intersection"),
            ("X", "the point the circle intersection solves for (formal)"),
            ("R_{90}", "rotation by +90 degrees"),
        ] {
            self.define(symbol, meaning);
        }
        vec![
            self.eq("d_{12}", "\\left|O_{2} - O_{1}\\right|, \\qquad \\ell = \\frac{r_{1}^{2} - r_{2}^{2} + d_{12}^{2}}{2 d_{12}}, \\qquad h = \\sigma \\sqrt{r_{1}^{2} - \\ell^{2}}"),
            self.eq("X", "O_{1} + \\frac{\\ell \\left(O_{2} - O_{1}\\right) + h R_{90} \\left(O_{2} - O_{1}\\right)}{d_{12}}, \\qquad R_{90} (x, y) = (-y, x)"),
        ]
    }

    /// A named point's defining equation (a circle centre of a step or chain).
    fn point_eq(&self, name: &PointName, qs: &[Quantity; 2]) -> Option<String> {
        self.define(&name.symbol, &name.meaning);
        self.vector_eq(&name.symbol, qs)
    }

    /// The centres and radii of one circle intersection: `centre1`, `centre2` named points (the
    /// second `None` for an IK target, already named), `x` the point solved for.
    fn circle(
        &self,
        c1: (&PointName, [Quantity; 2]),
        c2: (&PointName, Option<[Quantity; 2]>),
        x: &PointName,
        r: [Quantity; 2],
    ) -> Vec<String> {
        let mut eqs = Vec::new();
        eqs.extend(self.point_eq(c1.0, &c1.1));
        match c2.1 {
            Some(q) => eqs.extend(self.point_eq(c2.0, &q)),
            None => {
                self.define(&c2.0.symbol, &c2.0.meaning);
                eqs.push(self.eq(
                    &c2.0.symbol,
                    &format!("\\left({}, {}\\right)", c2.0.x, c2.0.y),
                ));
            }
        }
        for (centre, q) in [c1.0, c2.0].iter().zip(r) {
            let lhs = format!("\\left|{} - {}\\right|^{{2}}", x.symbol, centre.symbol);
            eqs.extend(self.eq_of(&lhs, q));
        }
        eqs
    }

    /// The position of a drawn point at the reference pose.
    fn at_reference(&self, p: [ExprId; 2]) -> Option<[f64; 2]> {
        let q = self.pose.as_ref().ok()?;
        let v = self
            .eval
            .eval_many(&p, q, &vec![0.0; q.len()], &HashMap::new())
            .ok()?;
        Some([v[0], v[1]])
    }

    /// A mode in mechanical words: on which side of the line `from → to` the point `x` lies
    /// for the sign `sigma` of h (+1: left, counter-clockwise), and how far off the line it is
    /// at the reference pose.
    pub(super) fn side_words(
        &self,
        x: DrawnPoint<'_>,
        from: DrawnPoint<'_>,
        to: DrawnPoint<'_>,
        sigma: f64,
    ) -> String {
        let left = sigma > 0.0;
        let mut words = format!(
            "${}$ lies {} of the line ${} \\to {}$",
            x.0.symbol,
            if left { "left" } else { "right" },
            from.0.symbol,
            to.0.symbol
        );
        if let (Some(px), Some(pa), Some(pb)) = (
            self.at_reference(x.1),
            self.at_reference(from.1),
            self.at_reference(to.1),
        ) {
            let (dx, dy) = (pb[0] - pa[0], pb[1] - pa[1]);
            let length = dx.hypot(dy);
            if length > 1e-12 {
                let cross = dx * (px[1] - pa[1]) - dy * (px[0] - pa[0]);
                // Where that side is on the page, for a line closer to horizontal or vertical.
                let page = if dx.abs() >= dy.abs() {
                    if (dx > 0.0) == left { "above" } else { "below" }
                } else if (dy > 0.0) == left {
                    "left of"
                } else {
                    "right of"
                };
                words.push_str(&format!(
                    " (looking from ${}$ to ${}$; on the page, {page} it), {} m off it at the reference pose",
                    from.0.symbol,
                    to.0.symbol,
                    fmt_num((cross / length).abs())
                ));
                if (cross > 0.0) != left {
                    words
                        .push_str(" (where it is on the other side: the pose is not in this mode)");
                }
            }
        }
        words
    }

    fn forward_kinematics(&self) -> Option<Section> {
        let model = &self.report.model;
        let l = &model.linkage;
        if self.report.loops.is_empty() {
            return None;
        }
        let mut blocks = vec![
            self.text("The passive coordinates follow from the actuated ones loop by loop, in dependency order. A loop with two unknown revolutes is a 2R dyad, solved in closed form by intersecting two circles, written once here with formal centres $O_1$, $O_2$, radii $r_1$, $r_2$ and result $X$ (each step below says which points of the mechanism they are); the sign $\\sigma$ of $h$ is the branch:"),
            Block::Equations(self.recipe_equations()),
            self.text("The sign $\\sigma = +1$ puts $X$ left of the line $O_1 \\to O_2$ (counter-clockwise of it), $\\sigma = -1$ right of it. Each angle is then the difference of two directions, evaluated in order, and wrapped by whole turns into $(\\bar q - \\pi, \\bar q + \\pi]$, $\\bar q$ the midpoint of the coordinate's limits (0 without limits). A circle intersection that does not exist ($r_1^2 - \\ell^2 < 0$) is reported as unreachable, never NaN."),
        ];
        self.define(
            "\\bar q",
            "midpoint of a coordinate's limits (wrapping centre)",
        );
        let points = &self.points;
        let geometry = &self.report.geometry;
        let joint_of = |u: usize| model.coordinates[u].joint;
        for (step, recipe) in self.report.loops.iter().enumerate() {
            match recipe {
                LoopRecipe::Dyad {
                    closure,
                    shape,
                    unknowns,
                    mode,
                    sign,
                    ..
                } => {
                    let u: Vec<String> = unknowns
                        .iter()
                        .map(|u| format!("${}$", self.coordinate(*u)))
                        .collect();
                    let x = loop_point(model, points, recipe);
                    let x_at = match shape {
                        DyadShape::Split => geometry.cuts[*closure].at,
                        DyadShape::Serial => geometry.joints[joint_of(unknowns[1])].at,
                    };
                    let c1 = (
                        &points.joints[joint_of(unknowns[0])],
                        geometry.joints[joint_of(unknowns[0])].at,
                    );
                    let c2 = match shape {
                        DyadShape::Split => (
                            &points.joints[joint_of(unknowns[1])],
                            geometry.joints[joint_of(unknowns[1])].at,
                        ),
                        DyadShape::Serial => {
                            (&points.closures[*closure], geometry.cuts[*closure].at)
                        }
                    };
                    let what = match shape {
                        DyadShape::Split => format!(
                            "a split dyad: {} turns the link of point a about ${}$, {} the link of point b about ${}$, and the pinned point ${}$ is the intersection",
                            u[0], c1.0.symbol, u[1], c2.0.symbol, x.symbol
                        ),
                        DyadShape::Serial => format!(
                            "a serial dyad: {} and {} turn two links in series from ${}$, the other end is pinned at the known ${}$, and the joint ${}$ between the two links is the intersection",
                            u[0], u[1], c1.0.symbol, c2.0.symbol, x.symbol
                        ),
                    };
                    blocks.push(self.text(&format!(
                        "Step {}: cut joint `{}`, {}: $O_1 = {}$, $O_2 = {}$, $X = {}$. Assembly mode {} (spec), so $\\sigma = {}$: {}.",
                        step + 1,
                        l.closures[*closure].name,
                        what,
                        c1.0.symbol,
                        c2.0.symbol,
                        x.symbol,
                        mode_word(*mode),
                        if *sign > 0.0 { "+1" } else { "-1" },
                        self.side_words((x, x_at), c1, c2, *sign)
                    )));
                    let centre = |centre, axis| Quantity::LoopCentre { step, centre, axis };
                    let mut eqs = self.circle(
                        (c1.0, [centre(0, 0), centre(0, 1)]),
                        (c2.0, Some([centre(1, 0), centre(1, 1)])),
                        x,
                        [
                            Quantity::LoopRadiusSq { step, centre: 0 },
                            Quantity::LoopRadiusSq { step, centre: 1 },
                        ],
                    );
                    for (k, u) in unknowns.iter().enumerate() {
                        if let Some(e) = self.eq_of(
                            &self.coordinate(*u),
                            Quantity::LoopAngle { step, unknown: k },
                        ) {
                            eqs.push(e);
                        }
                    }
                    blocks.push(Block::Equations(eqs));
                    let centres: Vec<String> = unknowns
                        .iter()
                        .map(|u| {
                            let bar = self.bar(*u);
                            format!("${bar} = {}$", fmt_num(self.report.limit_midpoint(*u)))
                        })
                        .collect();
                    blocks.push(self.text(&format!(
                        "Wrapping centres: {}. Angles are modulo $2\\pi$.",
                        centres.join(", ")
                    )));
                }
                LoopRecipe::Newton {
                    closures,
                    rows,
                    unknowns,
                } => {
                    let names: Vec<String> = closures
                        .iter()
                        .map(|c| self.code(&l.closures[*c].name))
                        .collect();
                    let r: Vec<String> = rows
                        .iter()
                        .map(|r| format!("$\\Phi_{{{}}}$", r + 1))
                        .collect();
                    let u: Vec<String> = unknowns
                        .iter()
                        .map(|u| format!("${}$", self.coordinate(*u)))
                        .collect();
                    blocks.push(self.text(&format!(
                        "Step {}: cut joint{} {}: no closed form (not two revolutes). Newton's method on {} = 0 for {}, from the caller's guess, with the Jacobian columns of the loop-closure section: at most {} iterations, stopping when the residual norm is below $10^{{-13}}$ m; a final residual above $10^{{-9}}$ m is reported as not converged.{}",
                        step + 1,
                        if closures.len() > 1 { "s" } else { "" },
                        names.join(", "),
                        r.join(", "),
                        u.join(", "),
                        model_kernel::NEWTON_ITERATIONS,
                        match closures.as_slice() {
                            [c] => format!(
                                " Newton keeps the branch of its guess, so the result must be in the assembly mode ({}, the sign of the normalised determinant of $\\partial \\Phi / \\partial ({})$ at the solution); one in the other mode is refused.",
                                mode_word(l.closures[*c].assembly_mode),
                                unknowns.iter().map(|u| self.coordinate(*u)).collect::<Vec<_>>().join(", ")
                            ),
                            _ => String::new(),
                        }
                    )));
                }
            }
        }
        Some(Section {
            title: "Forward kinematics of the loops".into(),
            blocks,
        })
    }

    fn task_points(&self) -> Option<Section> {
        let model = &self.report.model;
        let l = &model.linkage;
        if l.task_points.is_empty() {
            return None;
        }
        let dims = self.dims();
        let mut blocks = Vec::new();
        for (t, task) in l.task_points.iter().enumerate() {
            let place = match &task.at.point {
                Some(p) => self.code(&format!("{}.{p}", l.bodies[task.at.body].name)),
                None => format!(
                    "{} at {}",
                    self.code(&l.bodies[task.at.body].name),
                    self.vector_code(&task.at.position)
                ),
            };
            let jacobian = format!("J_{{{}}}", text_in_math(&task.name, self.target));
            self.define(
                &jacobian,
                &format!(
                    "Jacobian of task point {} over the tree coordinates",
                    task.name
                ),
            );
            blocks.push(self.text(&format!("Task point `{}` at {place}: position, Jacobian ${jacobian}$ over the tree coordinates, and its bias ${}$.", task.name, format_args!("\\dot {jacobian} \\dot q"))));
            let mut eqs = Vec::new();
            let name = |axis: usize| {
                format!(
                    "{}_{{{}}}",
                    ["X", "Y", "Z"][axis.min(2)],
                    text_in_math(&task.name, self.target)
                )
            };
            for axis in 0..dims {
                if let Some(e) = self.eq_of(&name(axis), Quantity::TaskPosition { task: t, axis }) {
                    eqs.push(e);
                }
            }
            for axis in 0..dims {
                for c in 0..model.n() {
                    let q = Quantity::TaskJacobian {
                        task: t,
                        row: axis,
                        col: c,
                    };
                    if !self.is_zero(q)
                        && let Some(e) = self.eq_of(
                            &format!(
                                "\\frac{{\\partial {}}}{{\\partial {}}}",
                                name(axis),
                                self.coordinate(c)
                            ),
                            q,
                        )
                    {
                        eqs.push(e);
                    }
                }
            }
            for axis in 0..dims {
                let q = Quantity::TaskBias { task: t, row: axis };
                if let Some(e) = self.eq_of(
                    &format!("(\\dot {jacobian} \\dot q)_{{{}}}", Self::axis_name(axis)),
                    q,
                ) {
                    eqs.push(e);
                }
            }
            blocks.push(Block::Equations(eqs));
            blocks.push(self.text(&format!("Over the actuated coordinates the Jacobian is ${jacobian} S$ and its bias ${jacobian} \\dot S \\dot q_a + \\dot {jacobian} \\dot q$, with $S$ of the reduced dynamics section (in closed form in the generated code, where every loop's passive block has at most three unknowns).")));
            if let Some(chains) = self.report.ik.get(t).and_then(|c| c.as_ref()) {
                let target = self.target_point(t);
                blocks.push(self.text(&format!(
                    "Inverse kinematics of `{}`: every chain reaching the point (the point's own chain first, then those pinned to it by cut joints) is a 2R dyad from the ground; each is solved for the target ${}$ by the circle intersection of the forward kinematics section with $O_1$ the chain's ground pivot, $O_2 = {}$ and $X$ its elbow. The working mode of a chain is the sign of $\\det \\partial {} / \\partial(q_{{proximal}}, q_{{distal}})$, the sign of the sine of its elbow angle. The proximal angle also has the half-angle form of the paper's Eq. 9 as corrected in errata 5, printed below chain $c$ from the same circle data: $\\tan(q_{{proximal}}/2) = u_c / v_c$ with $u_c = 2 r_1 Y' + \\sigma \\sqrt{{\\Delta_c}}$ and $v_c = r_1^2 + 2 r_1 X' - r_2^2 + d_{{12}}^2$, where $(X', Y') = {} - O_1$, $d_{{12}}^2 = X'^2 + Y'^2$ (the distance $d_{{12}}$ of the circle intersection) and $\\Delta_c = ((r_1 + r_2)^2 - d_{{12}}^2)(d_{{12}}^2 - (r_1 - r_2)^2)$.",
                    task.name,
                    target.symbol,
                    target.symbol,
                    target.symbol,
                    target.symbol,
                )));
                for (c, chain) in chains.iter().enumerate() {
                    let u0 = self.coordinate(chain.unknowns[0]);
                    let u1 = self.coordinate(chain.unknowns[1]);
                    let (pivot, elbow) = self.chain_points(chain);
                    blocks.push(self.text(&format!(
                        "Chain {} through `{}` (${u0}$ proximal about ${}$, ${u1}$ distal about the elbow ${}$): working mode {}{}, so $\\sigma = {}$: {}.",
                        c + 1,
                        chain.body,
                        pivot.0.symbol,
                        elbow.0.symbol,
                        mode_word(chain.mode),
                        if chain.mode_from_spec { " (spec)" } else { " (default: the spec gives none)" },
                        if chain.sign > 0.0 { "+1" } else { "-1" },
                        self.side_words(elbow, pivot, (&target, self.report.geometry.tasks[t].at), chain.sign)
                    )));
                    let centre = |axis| Quantity::IkCentre {
                        task: t,
                        chain: c,
                        axis,
                    };
                    let mut eqs = self.circle(
                        (pivot.0, [centre(0), centre(1)]),
                        (&target, None),
                        elbow.0,
                        [
                            Quantity::IkRadiusSq {
                                task: t,
                                chain: c,
                                centre: 0,
                            },
                            Quantity::IkRadiusSq {
                                task: t,
                                chain: c,
                                centre: 1,
                            },
                        ],
                    );
                    for (k, u) in chain.unknowns.iter().enumerate() {
                        if let Some(e) = self.eq_of(
                            &self.coordinate(*u),
                            Quantity::IkAngle {
                                task: t,
                                chain: c,
                                unknown: k,
                            },
                        ) {
                            eqs.push(e);
                        }
                    }
                    if let Some(e) = self.half_angle_eq(t, c, &u0) {
                        eqs.push(e);
                    }
                    blocks.push(Block::Equations(eqs));
                }
            }
        }
        Some(Section {
            title: "Task points and inverse kinematics".into(),
            blocks,
        })
    }

    /// The IK target of task point `t` as a named point: the paper's foot E, or `T_{name}`.
    pub(super) fn target_point(&self, t: usize) -> PointName {
        let task = &self.report.model.linkage.task_points[t].name;
        if paper::is_paper_device(self.report) && task == "foot" {
            return self.points.closures[0].clone();
        }
        PointName {
            symbol: format!("T_{{{}}}", text_in_math(task, self.target)),
            x: "X_{e}".into(),
            y: "Y_{e}".into(),
            meaning: format!("the inverse-kinematics target of `{task}`"),
            label: task.clone(),
        }
    }

    /// The ground pivot and the elbow of an IK chain, with their drawn positions.
    pub(super) fn chain_points(
        &self,
        chain: &super::content::IkRecipe,
    ) -> (DrawnPoint<'_>, DrawnPoint<'_>) {
        let report = self.report;
        let joint = |k: usize| report.model.coordinates[chain.unknowns[k]].joint;
        let point = |k: usize| {
            (
                &self.points.joints[joint(k)],
                report.geometry.joints[joint(k)].at,
            )
        };
        (point(0), point(1))
    }

    /// The index of chain `chain` of task `task` in the names of its half-angle parts and
    /// serial measure: the chain number, prefixed by the task's when several tasks have IK.
    pub(super) fn chain_index(&self, task: usize, chain: usize) -> String {
        let with_ik = self.report.ik.iter().filter(|c| c.is_some()).count();
        if with_ik > 1 {
            format!("{},{}", task + 1, chain + 1)
        } else {
            format!("{}", chain + 1)
        }
    }

    /// `q = 2 tan⁻¹(u_c / v_c) + offset`, u_c = 2 r1 Y′ ± √Δ_c, and Δ_c.
    pub(super) fn half_angle_eq(&self, task: usize, chain: usize, lhs: &str) -> Option<String> {
        let expr = |p| {
            self.report.expr(Quantity::HalfAngle {
                task,
                chain,
                part: p,
            })
        };
        let (n, d, o, disc) = (
            expr(HalfAnglePart::Numerator)?,
            expr(HalfAnglePart::Denominator)?,
            expr(HalfAnglePart::Offset)?,
            expr(HalfAnglePart::Discriminant)?,
        );
        let o = self.notation.tex(o);
        let offset = if o == "0" {
            String::new()
        } else if o.starts_with('-') {
            format!(" {o}")
        } else {
            format!(" + {o}")
        };
        let index = self.chain_index(task, chain);
        let task_name = &self.report.model.linkage.task_points[task].name;
        let (u, v, delta) = (
            format!("u_{{{index}}}"),
            format!("v_{{{index}}}"),
            format!("\\Delta_{{{index}}}"),
        );
        for (symbol, what) in [
            (&u, "numerator"),
            (&v, "denominator"),
            (&delta, "discriminant"),
        ] {
            self.define(
                symbol,
                &format!("{what} of the half-angle form of chain {index} of {task_name}"),
            );
        }
        let names = HashMap::from([(disc, delta.clone())]);
        let n = self.notation.tex_with(n, &names);
        let d = self.notation.tex(d);
        // Δ is a product of two sums: one row each.
        let arena = &self.report.model.arena;
        let factors: Vec<String> = match arena.node(disc) {
            crate::sym::Node::Mul(fs) => fs
                .iter()
                .map(|f| format!("\\left({}\\right)", self.notation.tex(*f)))
                .collect(),
            _ => vec![self.notation.tex(disc)],
        };
        // Written as rows: the fraction itself does not break, its parts do.
        let rows = |name: &str, tex: &str| -> String {
            let lines = break_lines(tex, BUDGET - 4);
            let mut s = format!("{name} &= {}", lines[0]);
            for l in &lines[1..] {
                s.push_str(&format!(" \\\\\n&\\quad {l}"));
            }
            s
        };
        let mut delta_rows = rows(&delta, &factors[0]);
        for f in &factors[1..] {
            for (k, l) in break_lines(f, BUDGET - 4).iter().enumerate() {
                let lead = if k == 0 { "\\cdot " } else { "" };
                delta_rows.push_str(&format!(" \\\\\n&\\quad {lead}{l}"));
            }
        }
        let body = format!(
            "{lhs} &= 2 \\tan^{{-1}}\\left(\\frac{{{u}}}{{{v}}}\\right){offset}, \\\\\n{}, \\\\\n{}, \\\\\n{}",
            rows(&u, &n),
            rows(&v, &d),
            delta_rows
        );
        Some(match self.target {
            Target::Markdown => format!("\\begin{{aligned}}\n{body}\n\\end{{aligned}}"),
            Target::Latex => body,
        })
    }

    fn centroids(&self) -> Section {
        let model = &self.report.model;
        let l = &model.linkage;
        let dims = self.dims();
        let mut blocks = vec![self.text(&format!(
            "Centroid $(X_b, Y_b{})$ of body $b$ (numbered as in the kinematic tree section) in the world frame, its velocity $\\dot X_b = \\sum_k (\\partial X_b / \\partial q_k) \\dot q_k$ (likewise for the other axes){}.",
            if dims == 3 { ", Z_b" } else { "" },
            if dims == 2 { ", and the body's absolute angular velocity $\\omega_b$" } else { "" }
        ))];
        let letters = ["X", "Y", "Z"];
        for (b, body) in l.bodies.iter().enumerate() {
            let mut eqs = Vec::new();
            for (axis, letter) in letters.iter().enumerate().take(dims) {
                if let Some(e) = self.eq_of(
                    &format!("{letter}_{{{}}}", b + 1),
                    Quantity::ComPosition { body: b, axis },
                ) {
                    eqs.push(e);
                }
            }
            for (axis, letter) in letters.iter().enumerate().take(dims) {
                if let Some(e) = self.eq_of(
                    &format!("\\dot {letter}_{{{}}}", b + 1),
                    Quantity::ComVelocity { body: b, axis },
                ) {
                    eqs.push(e);
                }
            }
            if let Some(e) = self.eq_of(
                &format!("\\omega_{{{}}}", b + 1),
                Quantity::AngularVelocity { body: b },
            ) {
                eqs.push(e);
            }
            blocks.push(self.text(&format!("Body {} (`{}`):", b + 1, body.name)));
            blocks.push(Block::Equations(eqs));
        }
        Section {
            title: "Centroids".into(),
            blocks,
        }
    }

    fn energies(&self) -> Section {
        let planar = self.dims() == 2;
        let definition = if planar {
            "K = \\frac{1}{2} \\sum_{b} \\left[J_{b} \\omega_{b}^{2} + m_{b} \\left(\\dot X_{b}^{2} + \\dot Y_{b}^{2}\\right)\\right] = \\frac{1}{2} \\dot q^{T} M(q) \\dot q"
        } else {
            "K = \\frac{1}{2} \\sum_{b} \\left[\\omega_{b}^{T} I_{b} \\omega_{b} + m_{b} \\left|\\dot p_{b}\\right|^{2}\\right] = \\frac{1}{2} \\dot q^{T} M(q) \\dot q"
        };
        let mut eqs = Vec::new();
        if let Some(e) = self.eq_of("K", Quantity::KineticEnergy) {
            eqs.push(e);
        }
        let mut eqv = Vec::new();
        if let Some(e) = self.eq_of("V", Quantity::PotentialEnergy) {
            eqv.push(e);
        }
        Section {
            title: "Energies".into(),
            blocks: vec![
                self.text(&format!(
                    "Kinetic energy, with $J_b$ the inertia about the centroid, $m_b$ the mass and $\\omega_b$ the absolute angular velocity of body $b$ (the centroid section): ${definition}$."
                )),
                Block::Equations(eqs),
                self.text(&format!("Potential energy, $V = -\\sum_b m_b (g_x X_b + g_y Y_b{})$ with $(g_x, g_y{})$ the gravity vector of the parameters section:", if planar { "" } else { " + g_z Z_b" }, if planar { "" } else { ", g_z" })),
                Block::Equations(eqv),
            ],
        }
    }

    fn dynamics(&self) -> Section {
        let n = self.report.model.n();
        let mut m = Vec::new();
        let mut zeros_m = 0;
        for i in 0..n {
            for j in i..n {
                let q = Quantity::MassMatrix { row: i, col: j };
                if self.is_zero(q) {
                    zeros_m += 1;
                } else if let Some(e) = self.eq_of(&format!("M_{{{}}}", self.ij(i, j)), q) {
                    m.push(e);
                }
            }
        }
        let mut c = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let q = Quantity::Coriolis { row: i, col: j };
                if !self.is_zero(q)
                    && let Some(e) = self.eq_of(&format!("c_{{{}}}", self.ij(i, j)), q)
                {
                    c.push(e);
                }
            }
        }
        let g: Vec<String> = (0..n)
            .filter_map(|i| self.eq_of(&format!("G_{{{}}}", i + 1), Quantity::Gravity { row: i }))
            .collect();
        let mut blocks = vec![
            self.text("Lagrange's equations of the tree, with $\\tau$ the actuator forces on the actuated rows and $\\lambda$ the cut-joint forces (see the constraint forces): $M(q) \\ddot q + C(q, \\dot q) \\dot q + G(q) = \\tau + \\Phi_q^{T} \\lambda$."),
            self.text(&format!(
                "Mass matrix, symmetric ($M_{{ji}} = M_{{ij}}$); {}:",
                if zeros_m > 0 { "the entries not listed are zero" } else { "every entry of the upper triangle" }
            )),
            Block::Equations(m),
            self.text("Coriolis and centrifugal matrix $C$ from the Christoffel symbols of $M$, so that $\\dot M - 2C$ is skew-symmetric; its entries are written $c_{ij}$ (lower case: $C_{13}$ is $\\cos(Q_1 + Q_3)$ in the paper's notation):"),
            Block::Equations(vec![self.eq(
                "c_{ij}",
                "\\frac{1}{2} \\sum_{k} \\left(\\frac{\\partial M_{ij}}{\\partial q_{k}} + \\frac{\\partial M_{ik}}{\\partial q_{j}} - \\frac{\\partial M_{jk}}{\\partial q_{i}}\\right) \\dot q_{k}",
            )]),
            self.text("The entries not listed are zero:"),
        ];
        if c.is_empty() {
            blocks.push(self.text("(all entries are zero)"));
        } else {
            blocks.push(Block::Equations(c));
        }
        blocks.push(self.text("Gravity, $G = \\partial V / \\partial q$:"));
        blocks.push(Block::Equations(g));
        Section {
            title: "Dynamics in tree coordinates".into(),
            blocks,
        }
    }

    fn matrix(&self, rows: &[Vec<String>]) -> String {
        let body: Vec<String> = rows.iter().map(|r| r.join(" & ")).collect();
        format!(
            "\\begin{{pmatrix}} {} \\end{{pmatrix}}",
            body.join(" \\\\ ")
        )
    }

    fn reduced(&self) -> Option<Section> {
        let model = &self.report.model;
        let (n, na) = (model.n(), model.na());
        if model.nc() == 0 {
            return None;
        }
        let defs = vec![
            self.eq("S", "\\begin{pmatrix} I \\\\ -\\Phi_{p}^{-1} \\Phi_{a} \\end{pmatrix}, \\qquad \\dot q = S \\dot q_{a}, \\qquad \\dot S \\dot q_{a} = \\begin{pmatrix} 0 \\\\ -\\Phi_{p}^{-1} \\dot\\Phi_{q} \\dot q \\end{pmatrix}"),
            self.eq("M_{r}", "S^{T} M S, \\qquad h_{r} = S^{T} \\left(M \\dot S \\dot q_{a} + C \\dot q + G\\right), \\qquad G_{r} = S^{T} G"),
            self.eq("\\tau", "M_{r} \\ddot q_{a} + h_{r}"),
        ];
        let mut blocks = vec![
            self.text("On the constraint manifold the velocities are $\\dot q = S \\dot q_a$, and projecting the tree dynamics with $S^T$ (which removes the cut-joint forces, $S^T \\Phi_q^T = 0$) gives the dynamics in the actuated coordinates:"),
            Block::Equations(defs),
            self.text("In the generated code $S$ is one straight-line body per function: each loop's passive block is inverted by its adjugate over its determinant (one division per loop, the determinant being that loop's parallel-singularity measure), block by block in loop-solve order; a spec whose loop blocks exceed three unknowns keeps a fixed-size LU factorisation of $\\Phi_p$. $\\Phi_a$ and $\\Phi_p$ are the column blocks of $\\Phi_q$ (the loop-closure section):"),
        ];
        let entry = |r: usize, c: usize| {
            self.tex(Quantity::ClosureJacobian { row: r, col: c })
                .unwrap_or_default()
        };
        let pa: Vec<Vec<String>> = (0..model.nc())
            .map(|r| (0..na).map(|c| entry(r, c)).collect())
            .collect();
        let pp: Vec<Vec<String>> = (0..model.nc())
            .map(|r| (na..n).map(|c| entry(r, c)).collect())
            .collect();
        let wide = |m: &Vec<Vec<String>>| {
            m.iter()
                .any(|r| r.iter().map(|s| visual_width(s) + 3).sum::<usize>() > BUDGET)
        };
        if !wide(&pa) && !wide(&pp) {
            blocks.push(Block::Equations(vec![
                self.eq("\\Phi_{a}", &self.matrix(&pa)),
                self.eq("\\Phi_{p}", &self.matrix(&pp)),
            ]));
        } else {
            let cols = |from: usize, to: usize| {
                (from..to)
                    .map(|c| format!("${}$", self.coordinate(c)))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            blocks.push(self.text(&format!(
                "($\\Phi_a$: the columns of {}; $\\Phi_p$: the columns of {}; entries as listed in the loop-closure section.)",
                cols(0, na),
                cols(na, n)
            )));
        }
        if let Ok(q) = &self.pose
            && let Ok(r) = self.eval.reduced(q, &vec![0.0; na])
        {
            let mr: Vec<Vec<String>> = r
                .mass
                .iter()
                .map(|row| row.iter().map(|v| fmt_num(*v)).collect())
                .collect();
            let gr: Vec<Vec<String>> = r.gravity.iter().map(|v| vec![fmt_num(*v)]).collect();
            blocks.push(self.text("At the reference pose (above), in SI units:"));
            blocks.push(Block::Equations(vec![
                self.eq("M_{r}", &self.matrix(&mr)),
                self.eq("G_{r}", &self.matrix(&gr)),
            ]));
        }
        Some(Section {
            title: "Reduced dynamics".into(),
            blocks,
        })
    }

    /// What each λ_r is, closure by closure: λ_r is the generalized force of row r of Φ, so a
    /// gap row's is a force on point a (its opposite on point b), a slot's the force along the
    /// slot's normal, a revolute's axis rows couples. Rows dropped as dependent have none.
    fn lambda_meaning(&self) -> String {
        let model = &self.report.model;
        let l = &model.linkage;
        let pins_only = l
            .closures
            .iter()
            .all(|c| c.joint == model_spec::CutJoint::Pin);
        if pins_only && l.kind == model_spec::Kind::Planar && model.closures.dependent.is_empty() {
            return "world frame; $\\lambda_{2k-1}, \\lambda_{2k}$ act on point a of the $k$-th cut joint in the plane, as $\\Phi = p_a - p_b$".into();
        }
        let lam = |r: usize| format!("$\\lambda_{{{}}}$", r + 1);
        let mut parts = Vec::new();
        for (k, c) in l.closures.iter().enumerate() {
            let rows = &model.closures.rows[k];
            let kept = &model.closures.kept[k];
            let row_of = |e: usize| kept.iter().position(|x| *x == e).map(|i| rows.start + i);
            let list = |es: &[usize]| -> Vec<String> {
                es.iter().filter_map(|e| row_of(*e)).map(lam).collect()
            };
            let name = self.code(&c.name);
            let mut said = Vec::new();
            let gap = list(&[0, 1, 2]);
            let axes: Vec<String> = (0..3)
                .filter_map(|e| row_of(e).map(|r| format!("{} ({})", lam(r), ["x", "y", "z"][e])))
                .collect();
            match &c.joint {
                model_spec::CutJoint::Pin | model_spec::CutJoint::Revolute { .. } if !gap.is_empty() => {
                    said.push(format!(
                        "{} the force on point a, world axes (its opposite on point b)",
                        axes.join(", ")
                    ));
                }
                model_spec::CutJoint::Slot { .. } if !gap.is_empty() => said.push(format!(
                    "{} the force on point a along the slot's normal $R_b n$ (the row is a length, so the multiplier is a force; none along the slot, which is free)",
                    gap[0]
                )),
                _ => {}
            }
            if matches!(c.joint, model_spec::CutJoint::Revolute { .. }) {
                let couples = list(&[3, 4]);
                if !couples.is_empty() {
                    said.push(format!(
                        "{} the couples of the axis rows: the moment $\\lambda (R_a u_a) \\times (R_b e_i)$ on body a, perpendicular to the axis (its opposite on body b), in N·m, none about the axis, which is free",
                        couples.join(", ")
                    ));
                }
            }
            let dropped: Vec<usize> = model
                .closures
                .dependent
                .iter()
                .filter(|d| d.closure == k)
                .map(|d| d.equation)
                .collect();
            if !dropped.is_empty() {
                let names = crate::mechanics::closure::equation_names(&c.joint, l.kind);
                let each: Vec<String> = dropped
                    .iter()
                    .map(|e| match (&c.joint, *e) {
                        (model_spec::CutJoint::Revolute { .. }, 3) => {
                            "$(R_a u_a) \\cdot (R_b e_1)$".to_string()
                        }
                        (model_spec::CutJoint::Revolute { .. }, 4) => {
                            "$(R_a u_a) \\cdot (R_b e_2)$".to_string()
                        }
                        _ => names.get(*e).copied().unwrap_or("?").to_string(),
                    })
                    .collect();
                said.push(format!(
                    "its equations {} were dropped as dependent (the closures' equations have rank {}), so they have no multiplier: the kept rows carry the whole load, as rigid links leave its split between dependent rows undetermined",
                    each.join(", "),
                    model.closures.rank.as_ref().map_or(0, |r| r.rank)
                ));
            }
            parts.push(format!("{name}: {}", said.join("; ")));
        }
        format!("one per row of $\\Phi$; {}", parts.join(". "))
    }

    fn constraint_forces(&self) -> Option<Section> {
        let model = &self.report.model;
        let (n, na) = (model.n(), model.na());
        if model.nc() == 0 {
            return None;
        }
        let mut blocks = vec![self.text(&format!(
            "The cut-joint forces $\\lambda$ ({}) come from the passive rows of the tree dynamics, where no actuator acts: $\\Phi_p^T \\lambda = (M \\ddot q + C \\dot q + G)_p$ with $\\ddot q = S \\ddot q_a + \\dot S \\dot q_a$, solved numerically (`constraint_forces`). Row by row:",
            self.lambda_meaning()
        ))];
        let mut eqs = Vec::new();
        for i in na..n {
            if let (Some(l), Some(r)) = (
                self.tex(Quantity::ConstraintLhs { coordinate: i }),
                self.tex(Quantity::ConstraintRhs { coordinate: i }),
            ) {
                let c = self.coordinate(i);
                eqs.push(self.eq(&format!("(\\Phi_p^{{T}} \\lambda)_{{{c}}}"), &l));
                eqs.push(self.eq(&format!("(M \\ddot q + C \\dot q + G)_{{{c}}}"), &r));
            }
        }
        blocks.push(Block::Equations(eqs));
        Some(Section {
            title: "Constraint forces".into(),
            blocks,
        })
    }

    /// The base parameters: the minimal set the actuated forces determine, each with its
    /// definition over the standard parameters and its value at the spec's defaults.
    fn base_parameters(&self) -> Section {
        let model = &self.report.model;
        let title = "Base parameters".to_string();
        let base = match crate::identify::BaseParameters::find(model) {
            Ok(b) => b,
            Err(e) => {
                return Section {
                    title,
                    blocks: vec![
                        self.text(&format!("The base parameters could not be found: {e}.")),
                    ],
                };
            }
        };
        let standard = &model.regressor.parameters;
        let values: std::collections::HashMap<String, f64> = self
            .report
            .values
            .iter()
            .map(|(k, v)| (k.clone(), *v))
            .collect();
        let mut arena = model.arena.clone();
        let rows: Vec<Vec<String>> = base
            .parameters
            .iter()
            .enumerate()
            .map(|(j, b)| {
                let e = base.value(model, &mut arena, j);
                let v = arena.eval_f64(e, &values).unwrap_or(f64::NAN);
                vec![
                    (j + 1).to_string(),
                    self.code(&b.name),
                    self.code(&b.definition),
                    format!("{v:.6e}"),
                ]
            })
            .collect();
        let unidentifiable: Vec<String> = base
            .unidentifiable
            .iter()
            .map(|k| self.code(&standard[*k].name))
            .collect();
        let mut blocks = vec![self.text(&format!(
            "The actuated forces are linear in the standard parameters: per body its mass `m`, first moment (mass times centre of mass: `mx`, `my`, `mz`, body frame) and inertia about its frame's origin (`ixx` to `izz`; a planar body only `izz`, `mx`, `my`, `m`), per drive its inertia `ia` and, where it has friction, `fv` and `fc`: the actuated forces are the tree regressor, projected through the closures, times the vector of these parameters. Of the {} standard parameters, {} combinations are determined by the motion (the rank of the regressor stacked over random consistent states, by a rank-revealing orthogonalisation checked against an SVD; condition number of the scaled stack {:.1e}); each dependent parameter regroups into the ones kept before it, with coefficients fitted over the runtime geometry and recognised exactly where possible. The emitted `regressor` holds the projected columns of the parameters kept, and `base_parameter_values` the map below, so that `regressor` times `base_parameter_values` is `inverse_dynamics`.",
            standard.len(),
            base.parameters.len(),
            base.condition
        ))];
        blocks.push(self.table(
            &["#", "base parameter", "definition", "value at the defaults"],
            "rllr",
            rows,
        ));
        if !unidentifiable.is_empty() {
            blocks.push(self.text(&format!(
                "No effect on the actuated forces (not identifiable): {}.",
                unidentifiable.join(", ")
            )));
        }
        Section { title, blocks }
    }

    fn singularities(&self) -> Section {
        let l = &self.report.model.linkage;
        let mut blocks = Vec::new();
        let mut any = false;
        for (t, chains) in self.report.ik.iter().enumerate() {
            let Some(chains) = chains else { continue };
            any = true;
            let target = self.target_point(t);
            let which: Vec<String> = chains
                .iter()
                .enumerate()
                .map(|(c, chain)| {
                    let (pivot, elbow) = self.chain_points(chain);
                    format!(
                        "$s_{{{}}}$: $O_1 = {}$, $X = {}$",
                        self.chain_index(t, c),
                        pivot.0.symbol,
                        elbow.0.symbol
                    )
                })
                .collect();
            blocks.push(self.text(&format!(
                "Serial (type I) singularities of the chains reaching `{}`: the sine of each chain's elbow angle, $(X - O_1) \\times (O_2 - X) / (r_1 r_2)$ with the circle intersection of the chain ($O_2 = {}$; {}), zero when the chain is stretched or folded; its sign is the working mode (`{}_serial_measures`).",
                l.task_points[t].name,
                target.symbol,
                which.join(", "),
                l.task_points[t].name.to_lowercase()
            )));
            let eqs = (0..chains.len())
                .filter_map(|c| {
                    let q = Quantity::SerialMeasure { task: t, chain: c };
                    let lhs = format!("s_{{{}}}", self.chain_index(t, c));
                    self.eq_of(&lhs, q)?;
                    let rhs = self.tex(q)?;
                    let at = self
                        .at_pose(q)
                        .map(|v| format!(" \\qquad \\text{{(reference pose: {})}}", fmt_num(v)))
                        .unwrap_or_default();
                    Some(self.eq(&lhs, &format!("{rhs}{at}")))
                })
                .collect();
            blocks.push(Block::Equations(eqs));
        }
        if !self.report.loops.is_empty() {
            any = true;
            blocks.push(self.text("Parallel (type II) singularities of the loops: for each loop step, the determinant of its passive block of $\\Phi_q$ (its rows, the columns of its unknowns in model order) divided by the product of the block's column norms, in $[-1, 1]$ and zero at the singularity; its sign is the assembly mode (`parallel_measures`). Near zero the actuators cannot hold the loop and the constraint forces grow without bound."));
            let eqs = (0..self.report.loops.len())
                .map(|k| {
                    let q = Quantity::ParallelMeasure { step: k };
                    self.define(
                        &format!("p_{{{}}}", k + 1),
                        &format!("parallel measure of loop step {k}"),
                    );
                    let at = self
                        .at_pose(q)
                        .map(|v| format!(" \\qquad \\text{{(reference pose: {})}}", fmt_num(v)))
                        .unwrap_or_default();
                    match self.tex(q) {
                        Some(rhs) => self.eq(&format!("p_{{{}}}", k + 1), &format!("{rhs}{at}")),
                        None => self.eq(
                            &format!("p_{{{}}}", k + 1),
                            "\\text{(block larger than 3x3: numeric only)}",
                        ),
                    }
                })
                .collect();
            blocks.push(Block::Equations(eqs));
        }
        if !any {
            blocks.push(self.text("No loops and no closed-form inverse kinematics: no singularity measures are emitted."));
        }
        Section {
            title: "Singularity measures".into(),
            blocks,
        }
    }

    /// A formula's value at the reference pose (zero velocities).
    pub(super) fn at_pose(&self, q: Quantity) -> Option<f64> {
        let pose = self.pose.as_ref().ok()?;
        let n = self.report.model.n();
        self.eval.formula(q, pose, &vec![0.0; n]).ok()
    }

    fn op_counts(&self) -> Section {
        let mut rows = Vec::new();
        let mut total = crate::sym::OpCounts::default();
        for (name, c) in &self.report.op_counts {
            total = total.plus(*c);
            rows.push(vec![
                self.code(name),
                c.adds.to_string(),
                c.muls.to_string(),
                c.divs.to_string(),
                c.trig.to_string(),
                c.sqrts.to_string(),
                c.total().to_string(),
            ]);
        }
        rows.push(vec![
            "all of the above".into(),
            total.adds.to_string(),
            total.muls.to_string(),
            total.divs.to_string(),
            total.trig.to_string(),
            total.sqrts.to_string(),
            total.total().to_string(),
        ]);
        let helpers = self.kernel_calls();
        let mut blocks_after = Vec::new();
        if !helpers.is_empty() {
            let (ci, wa) = (CIRCLE_INTERSECTION_OPS, WRAP_ANGLE_OPS);
            let mut rows = vec![
                vec![
                    "`model_kernel::circle_intersection`, per call".to_string(),
                    ci.adds.to_string(),
                    ci.muls.to_string(),
                    ci.divs.to_string(),
                    ci.trig.to_string(),
                    ci.sqrts.to_string(),
                    ci.total().to_string(),
                ],
                vec![
                    "`model_kernel::wrap_angle`, per call (and one `floor`)".to_string(),
                    wa.adds.to_string(),
                    wa.muls.to_string(),
                    wa.divs.to_string(),
                    wa.trig.to_string(),
                    wa.sqrts.to_string(),
                    wa.total().to_string(),
                ],
            ];
            for (name, circles, wraps) in &helpers {
                let Some((_, own)) = self.report.op_counts.iter().find(|(n, _)| n == name) else {
                    continue;
                };
                let mut with = *own;
                for _ in 0..*circles {
                    with = with.plus(ci);
                }
                for _ in 0..*wraps {
                    with = with.plus(wa);
                }
                rows.push(vec![
                    format!(
                        "{} with its {circles} + {wraps} kernel calls",
                        self.code(name)
                    ),
                    with.adds.to_string(),
                    with.muls.to_string(),
                    with.divs.to_string(),
                    with.trig.to_string(),
                    with.sqrts.to_string(),
                    with.total().to_string(),
                ]);
            }
            blocks_after.push(self.text("The rows above count the generated straight-line code only. The closed-form solvers also call two functions of the kernel crate, not counted there: the circle intersection of each loop step and IK chain (its square roots and divisions: $d_{12}$, $h$, $\\ell$ and the division by $d_{12}$) and the wrapping of each angle. Their operations as `generated/kernel/src/geometry.rs` writes them (finiteness checks and comparisons left out; the test `report_counts` runs them on a number type that counts), and the solvers' totals with them:"));
            blocks_after.push(self.table(
                &["Function", "add", "mul", "div", "trig", "sqrt", "total"],
                "lrrrrrr",
                rows,
            ));
        }
        let mut blocks = vec![
                self.text(&format!(
                    "Floating-point operations of the straight-line code of each symbolic function of `generated::{}` (after folding the fixed parameters, one `sincos` per angle with angle sums by the addition formulas, and common-subexpression elimination), as in the `Cost:` line of each function's documentation; `trig` counts `libm` calls (a `sincos` is one). The reduction onto the actuated coordinates (`velocity_map`, `reduced_dynamics`, `inverse_dynamics` and the rest) is fused into the same straight-line code where the loops allow the closed form, and counted; the `*_at` twins read the coordinates' sines and cosines from a `Kinematics` state instead of computing them.",
                    self.report.model.linkage.name
                )),
                self.table(&["Function", "add", "mul", "div", "trig", "sqrt", "total"], "lrrrrrr", rows),
        ];
        blocks.extend(blocks_after);
        Section {
            title: "Operation counts of the emitted functions".into(),
            blocks,
        }
    }

    /// The emitted functions that call the kernel's circle intersection and angle wrapping in
    /// closed form: `(function, circle intersections, wrapped angles)`. Newton steps call
    /// neither (their iterations are not straight-line code and are not counted at all).
    fn kernel_calls(&self) -> Vec<(String, usize, usize)> {
        let mut out = Vec::new();
        let dyads = self
            .report
            .loops
            .iter()
            .filter(|l| matches!(l, LoopRecipe::Dyad { .. }))
            .count();
        if dyads > 0 {
            out.push(("passive_coordinates".to_string(), dyads, 2 * dyads));
        }
        for (t, chains) in self.report.ik.iter().enumerate() {
            if let Some(chains) = chains {
                let name = self.report.model.linkage.task_points[t].name.to_lowercase();
                out.push((
                    format!("{name}_inverse_kinematics"),
                    chains.len(),
                    2 * chains.len(),
                ));
            }
        }
        out
    }

    fn plain(&self) -> Section {
        let mut lines = Vec::new();
        for (q, e) in self.report.formulas() {
            if let Some(label) = plain_label(self.report, q) {
                let text = self.notation.plain(e);
                if text.len() > 4 * MAX_PRINTED {
                    lines.push(format!(
                        "{label} = (not printed: {} characters)",
                        text.len()
                    ));
                } else {
                    lines.push(format!("{label} = {text}"));
                }
            }
        }
        let mut sorted: Vec<(usize, String)> = lines
            .into_iter()
            .map(|l| (function_rank(&self.report.op_counts, &l), l))
            .collect();
        sorted.sort_by_key(|a| a.0);
        Section {
            title: PLAIN_TEXT_HEADING.into(),
            blocks: vec![
                self.text("The formulas above that have a generated counterpart, in plain text, labelled with the generated function and its 0-based indices; the same expressions, ready for a computer-algebra system. Every entry is listed, zeros included, except the lower triangle of the symmetric mass matrix: `mass_matrix[j][i]` is `mass_matrix[i][j]`, listed for $i \\le j$ only."),
                Block::Plain(Plain {
                    summary: "Plain text".into(),
                    lines: sorted.into_iter().map(|(_, l)| l).collect(),
                }),
            ],
        }
    }
}

/// Position of a plain line's function in emission order (then as printed).
fn function_rank(counts: &[(String, crate::sym::OpCounts)], line: &str) -> usize {
    let name = line.split(['[', ' ']).next().unwrap_or("");
    counts
        .iter()
        .position(|(n, _)| n == name)
        .unwrap_or(counts.len())
}

pub(super) fn mode_word(m: AssemblyMode) -> &'static str {
    match m {
        AssemblyMode::Positive => "positive",
        AssemblyMode::Negative => "negative",
    }
}

impl Doc {
    /// The document of `report` for `target`.
    pub fn build(report: &Report, target: Target) -> Doc {
        let b = Builder::new(report, target);
        let l = &report.model.linkage;
        // Each section in order, with its name for the symbol table's records.
        type Part<'b, 'r> = (
            &'static str,
            Box<dyn Fn(&'b Builder<'r>) -> Option<Section> + 'b>,
        );
        let mut parts: Vec<Part<'_, '_>> = vec![
            (
                "intro",
                Box::new(|b: &Builder| {
                    Some(Section {
                        title: String::new(),
                        blocks: b.intro(),
                    })
                }),
            ),
            ("mechanism", Box::new(|b: &Builder| Some(b.mechanism()))),
            ("parameters", Box::new(|b: &Builder| Some(b.parameters()))),
            ("coordinates", Box::new(|b: &Builder| Some(b.coordinates()))),
            ("kinematic tree", Box::new(|b: &Builder| Some(b.tree()))),
            ("loop closures", Box::new(|b: &Builder| b.closures())),
            (
                "forward kinematics",
                Box::new(|b: &Builder| b.forward_kinematics()),
            ),
            ("task points", Box::new(|b: &Builder| b.task_points())),
            ("centroids", Box::new(|b: &Builder| Some(b.centroids()))),
            ("energies", Box::new(|b: &Builder| Some(b.energies()))),
            ("dynamics", Box::new(|b: &Builder| Some(b.dynamics()))),
            ("reduced dynamics", Box::new(|b: &Builder| b.reduced())),
            (
                "constraint forces",
                Box::new(|b: &Builder| b.constraint_forces()),
            ),
            (
                "singularities",
                Box::new(|b: &Builder| Some(b.singularities())),
            ),
            (
                "operation counts",
                Box::new(|b: &Builder| Some(b.op_counts())),
            ),
            (
                "base parameters",
                Box::new(|b: &Builder| Some(b.base_parameters())),
            ),
        ];
        if paper::is_paper_device(report) {
            parts.push((
                "paper comparison",
                Box::new(|b: &Builder| Some(paper::comparison(b))),
            ));
        }
        if target == Target::Markdown {
            parts.push(("plain text", Box::new(|b: &Builder| Some(b.plain()))));
        }
        let mut intro = Vec::new();
        let mut sections = Vec::new();
        for (place, build) in &parts {
            b.notation.set_place(place);
            if let Some(section) = build(&b) {
                if *place == "intro" {
                    intro = section.blocks;
                } else {
                    sections.push(section);
                }
            }
        }
        // Number the sections (the prose refers to them by number).
        for (i, s) in sections.iter_mut().enumerate() {
            s.title = prose(&format!("{}. {}", i + 1, s.title), target);
        }
        Doc {
            target,
            header: format!(
                "@generated by model-gen {} from {}. Do not edit: regenerate with `{}`.",
                env!("CARGO_PKG_VERSION"),
                l.source,
                super::refresh_command(&l.source, &l.name)
            ),
            title: prose(&format!("{}: equations for audit", l.name), target),
            intro,
            sections,
            symbols: b.notation.table(),
        }
    }
}

/// The drawing of `report` at its reference pose (the tree at the limit midpoints when the
/// loops do not close there).
pub fn drawing(report: &Report) -> Drawing {
    let eval = Evaluator::new(report);
    let n = report.model.n();
    let (q, caption) = match eval.reference_pose() {
        Ok(q) => (
            q,
            "Reference pose: actuated coordinates at their limit midpoints, passive ones solved in the spec's assembly modes".to_string(),
        ),
        Err(e) => (
            (0..n).map(|i| report.limit_midpoint(i)).collect(),
            format!("Tree at the limit midpoints (the loops do not close there: {e})"),
        ),
    };
    let at = |p: [ExprId; 2]| -> Option<[f64; 2]> {
        let v = eval
            .eval_many(&p, &q, &vec![0.0; n], &HashMap::new())
            .ok()?;
        Some([v[0], v[1]])
    };
    let title = format!(
        "generated by model-gen {} from {}: {} at its reference pose",
        env!("CARGO_PKG_VERSION"),
        report.model.linkage.source,
        report.model.linkage.name
    );
    draw(&report.geometry, &at, &title, &caption).unwrap_or_else(|| Drawing {
        title,
        caption: "The mechanism could not be evaluated at its reference pose".into(),
        width: "400.0".into(),
        height: "60.0".into(),
        caption_y: "40.0".into(),
        lines: vec![],
        circles: vec![],
        polygons: vec![],
        labels: vec![],
    })
}
