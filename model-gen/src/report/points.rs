//! Names of the mechanism's points, shared by the equations and the drawing: the point where
//! each joint sits and the point each cut joint pins. The circle intersections of the loops and
//! of the inverse kinematics are printed with these names (the elbow of chain 1 is `B_1`, not a
//! generic `X`), so that a symbol names one point in the whole report and the drawing labels
//! the same point with the same name.
//!
//! The paper's device keeps the paper's letters: the ground pivots A1 (Q1) and A2 (Q2), the
//! elbows B1 (Q3) and B2 (Q4), the foot E with coordinates (X_e, Y_e); in the leg spec the hip
//! and the knee are the pivot A3 and the elbow B3 of the third chain reaching the foot. Other
//! specs name a joint's point after its coordinate (`P_{θ2}`) and a cut joint's after the cut
//! joint (`P_{pin}`).

use super::notation::{Target, name_tex, text_for, text_in_math};
use crate::mechanics::Model;

/// How one point is written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PointName {
    /// The point in math (Markdown form; `\text{…}` keeps its underscores).
    pub symbol: String,
    /// Its world coordinates in math.
    pub x: String,
    pub y: String,
    /// What the point is, in words.
    pub meaning: String,
    /// Its name in the drawing (plain text): the paper's letter, else the joint's coordinate
    /// or the cut joint's label.
    pub label: String,
}

impl PointName {
    fn new(symbol: String, label: String, meaning: String) -> PointName {
        // `A_{1}` → `A_{1,x}`; `E` → `E_{x}`.
        let component = |axis: &str| match symbol.strip_suffix('}') {
            Some(head) if symbol.contains("_{") => format!("{head},{axis}}}"),
            _ => format!("{symbol}_{{{axis}}}"),
        };
        PointName {
            x: component("x"),
            y: component("y"),
            symbol,
            meaning,
            label,
        }
    }
}

/// The points of one model.
#[derive(Debug, Clone, Default)]
pub struct Points {
    /// Per joint (spec order): where the joint sits.
    pub joints: Vec<PointName>,
    /// Per cut joint (spec order): the point it pins.
    pub closures: Vec<PointName>,
}

impl Points {
    /// The names written for `target` (LaTeX escapes the underscores of `\text{…}`).
    pub fn for_target(&self, target: Target) -> Points {
        let convert = |p: &PointName| PointName {
            symbol: text_for(&p.symbol, target),
            x: text_for(&p.x, target),
            y: text_for(&p.y, target),
            meaning: p.meaning.clone(),
            label: p.label.clone(),
        };
        Points {
            joints: self.joints.iter().map(convert).collect(),
            closures: self.closures.iter().map(convert).collect(),
        }
    }
}

/// The paper's letters for the device's joints, by coordinate name: (symbol, label, what).
const PAPER_JOINTS: [(&str, &str, &str, &str); 6] = [
    ("Q1", "A_{1}", "A1", "the ground pivot of Q1 (link 1)"),
    ("Q2", "A_{2}", "A2", "the ground pivot of Q2 (link 2)"),
    (
        "Q3",
        "B_{1}",
        "B1",
        "the elbow between links 1 and 3 (joint Q3)",
    ),
    (
        "Q4",
        "B_{2}",
        "B2",
        "the elbow between links 2 and 4 (joint Q4)",
    ),
    (
        "rho1",
        "A_{3}",
        "A3",
        "the hip (joint rho1, the pivot of the leg)",
    ),
    (
        "rho2",
        "B_{3}",
        "B3",
        "the knee (joint rho2, the elbow of the leg)",
    ),
];

/// Whether `model` is the paper's five-bar device (with or without the leg): coordinates Q1..Q4
/// with the foot loop first.
pub fn is_paper_model(model: &Model) -> bool {
    matches!(model.linkage.name.as_str(), "knee_5bar" | "knee_5bar_leg")
        && model.coordinates.len() >= 4
        && model.coordinates[..4]
            .iter()
            .zip(["Q1", "Q2", "Q3", "Q4"])
            .all(|(c, n)| c.name == n)
}

/// The names of the points of `model`.
pub fn points(model: &Model) -> Points {
    let l = &model.linkage;
    let paper = is_paper_model(model);
    let joints = l
        .joints
        .iter()
        .map(|j| {
            let letter = PAPER_JOINTS
                .iter()
                .find(|(c, ..)| paper && *c == j.coordinate);
            match letter {
                Some((_, symbol, label, what)) => PointName::new(
                    symbol.to_string(),
                    label.to_string(),
                    format!("point {label}, {what}"),
                ),
                None => PointName::new(
                    format!("P_{{{}}}", name_tex(&j.coordinate, Target::Markdown)),
                    j.coordinate.clone(),
                    format!("the point of joint {}", j.coordinate),
                ),
            }
        })
        .collect();
    let closures = l
        .closures
        .iter()
        .map(|c| {
            if paper && (c.name == "foot" || c.name == "heel") {
                let mut p = PointName::new(
                    "E".into(),
                    "E".into(),
                    "point E, the foot (tip of link 3, where link 4 and the heel are pinned)"
                        .into(),
                );
                // The paper's names of the foot's coordinates.
                p.x = "X_{e}".into();
                p.y = "Y_{e}".into();
                p
            } else {
                PointName::new(
                    format!("P_{{{}}}", text_in_math(&c.name, Target::Markdown)),
                    format!("cut joint {}", c.name),
                    match c.joint {
                        // A slot's point `a` runs along b's line: nothing is pinned there.
                        model_spec::CutJoint::Slot { .. } => {
                            format!("the point that runs in the slot of cut joint {}", c.name)
                        }
                        _ => format!("the point pinned by the cut joint {}", c.name),
                    },
                )
            }
        })
        .collect();
    Points { joints, closures }
}
