//! Drives: a joint's `drive` table (or its `armature` shorthand), with the defaults filled in
//! and every value held to what a drive can be at the parameter defaults: inertias, friction
//! and stiffness not negative (stiffness and the smooth sign's width positive), a gear ratio
//! that is not zero. Values written as expressions over runtime parameters are held to the
//! same rules when the parameters change (`Linkage::parameter_values`).

use super::Cx;
use crate::diagnostic::{Problem, Problems};
use crate::document::{Num, RawJoint};
use crate::expr::Expr;
use crate::linkage::{DEFAULT_COULOMB_VELOCITY, Drive};

/// What a drive value must be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Rule {
    NotNegative,
    Positive,
    NotZero,
}

impl Rule {
    pub fn holds(self, v: f64) -> bool {
        match self {
            Rule::NotNegative => v >= 0.0,
            Rule::Positive => v > 0.0,
            Rule::NotZero => v != 0.0,
        }
    }

    pub fn words(self) -> &'static str {
        match self {
            Rule::NotNegative => "must not be negative",
            Rule::Positive => "must be > 0",
            Rule::NotZero => "must not be zero",
        }
    }
}

/// Each drive key and its rule.
pub(crate) const RULES: [(&str, Rule); 7] = [
    ("gear_ratio", Rule::NotZero),
    ("rotor_inertia", Rule::NotNegative),
    ("armature", Rule::NotNegative),
    ("viscous", Rule::NotNegative),
    ("coulomb", Rule::NotNegative),
    ("coulomb_velocity", Rule::Positive),
    ("stiffness", Rule::Positive),
];

/// The drive of joint `j` (`what`: "joint `Q1`"), or `None` when it gives none.
pub(crate) fn check(cx: &Cx, j: &RawJoint, what: &str, problems: &mut Problems) -> Option<Drive> {
    let value = |num: Option<&Num>, key: &str, default: f64, problems: &mut Problems| -> Expr {
        let Some(num) = num else {
            return Expr::Num(default);
        };
        let rule = RULES.iter().find(|(k, _)| *k == key).map(|(_, r)| *r);
        let (expr, v) = cx.scalar(num, &format!("`{key}` of the drive of {what}"), problems);
        if let (Some(v), Some(rule)) = (v, rule)
            && !rule.holds(v)
        {
            problems.push(Problem::new(
                num.span.clone(),
                format!("`{key}` of the drive of {what} {} but is {v}", rule.words()),
                rule.words(),
            ));
        }
        expr
    };
    match (&j.drive, &j.armature) {
        (Some(d), shorthand) => {
            if let Some(a) = shorthand {
                problems.push(
                    Problem::new(
                        a.span.clone(),
                        format!("{what} gives both `armature` and a `drive` table"),
                        "give the armature inside the drive",
                    )
                    .note("`armature = …` is shorthand for `drive = { armature = … }`"),
                );
            }
            Some(Drive {
                gear_ratio: value(d.gear_ratio.as_ref(), "gear_ratio", 1.0, problems),
                rotor_inertia: value(d.rotor_inertia.as_ref(), "rotor_inertia", 0.0, problems),
                armature: value(d.armature.as_ref(), "armature", 0.0, problems),
                viscous: value(d.viscous.as_ref(), "viscous", 0.0, problems),
                coulomb: value(d.coulomb.as_ref(), "coulomb", 0.0, problems),
                coulomb_velocity: value(
                    d.coulomb_velocity.as_ref(),
                    "coulomb_velocity",
                    DEFAULT_COULOMB_VELOCITY,
                    problems,
                ),
                stiffness: d
                    .stiffness
                    .as_ref()
                    .map(|s| value(Some(s), "stiffness", 0.0, problems)),
            })
        }
        (None, Some(a)) => Some(Drive::armature(value(Some(a), "armature", 0.0, problems))),
        (None, None) => None,
    }
}
