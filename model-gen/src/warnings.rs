//! What a spec declares that the generated code will not use: accepted (the spec is valid) but
//! worth saying, with the place in the spec, so that a key never sits there silently ignored.
//! `model-gen check` and `generate` print these, and `generated/build.rs` passes them to cargo.

use crate::mechanics::Model;
use model_spec::{Located, NameKind};

/// One warning, located in the spec's files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Warning {
    pub file: String,
    pub line: usize,
    pub col: usize,
    pub message: String,
    /// Why, and what to do.
    pub note: String,
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}:{}:{}: warning: {}\n  note: {}",
            self.file, self.line, self.col, self.message, self.note
        )
    }
}

/// Every warning for `model`, in spec order.
pub fn of(model: &Model) -> Vec<Warning> {
    let linkage = &model.linkage;
    let mut out = dependent_rows(model);
    for (task, derived) in linkage.task_points.iter().zip(&model.tasks) {
        if task.working_modes.is_empty() || derived.ik.is_some() {
            continue;
        }
        let span = linkage
            .name_span(NameKind::TaskPoint, &task.name)
            .unwrap_or(0..0);
        let message = format!(
            "task point `{}` gives `working_modes`, but no inverse kinematics is generated for it, so they are unused",
            task.name
        );
        let located = model_spec::located_in(
            linkage.sources(),
            vec![Located::new(span, message.clone(), "working_modes unused")],
        );
        let (file, line, col) = located
            .items
            .first()
            .map(|d| (d.file.clone(), d.line, d.col))
            .unwrap_or_else(|| (linkage.source.clone(), 1, 1));
        out.push(Warning {
            file,
            line,
            col,
            message,
            note: "closed-form IK is generated for planar chains of two revolute joints from the ground (one per point pinned to the task point, covering every coordinate); remove `working_modes` or make the chains such".into(),
        });
    }
    out
}

/// Closure rows dropped as dependent (mechanics/redundancy.rs): accepted, and said, one
/// warning per closure that lost rows, so that an over-constrained spec never passes silently.
fn dependent_rows(model: &Model) -> Vec<Warning> {
    let linkage = &model.linkage;
    let Some(rank) = &model.closures.rank else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for (c, closure) in linkage.closures.iter().enumerate() {
        let dropped: Vec<usize> = model
            .closures
            .dependent
            .iter()
            .filter(|d| d.closure == c)
            .map(|d| d.equation)
            .collect();
        if dropped.is_empty() {
            continue;
        }
        let names = crate::mechanics::closure::equation_names(&closure.joint, linkage.kind);
        let list: Vec<String> = dropped
            .iter()
            .map(|e| format!("{} ({})", e + 1, names.get(*e).copied().unwrap_or("?")))
            .collect();
        let message = format!(
            "closure `{}`: equation{} {} of its {} dropped as dependent (the closures' {} equations have rank {} at {} assembled states)",
            closure.name,
            if list.len() == 1 { "" } else { "s" },
            list.join(", "),
            names.len(),
            rank.equations,
            rank.rank,
            rank.states,
        );
        let span = linkage
            .name_span(NameKind::Closure, &closure.name)
            .unwrap_or(0..0);
        let located = model_spec::located_in(
            linkage.sources(),
            vec![Located::new(
                span,
                message.clone(),
                "dependent rows dropped",
            )],
        );
        let (file, line, col) = located
            .items
            .first()
            .map(|d| (d.file.clone(), d.line, d.col))
            .unwrap_or_else(|| (linkage.source.clone(), 1, 1));
        out.push(Warning {
            file,
            line,
            col,
            message,
            note: format!(
                "the mechanism moves by its geometry (mobility {} coordinates − rank {} = {}); the loop solves use the kept rows and check the dropped ones, and the dropped rows' constraint forces are taken as zero (λ has the kept rows only)",
                model.n(),
                rank.rank,
                model.n() - rank.rank
            ),
        });
    }
    out
}
