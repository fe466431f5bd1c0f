//! Parameters: each one's kind (fixed, runtime with its range, derived from an expression),
//! names that resolve, derived parameters that do not refer to each other in a cycle, the
//! dependency order the `Linkage` lists them in, and their values at the defaults, which the
//! physical checks of bodies and joints evaluate against.

use super::names::{Namespace, check_identifier, unknown};
use crate::diagnostic::{Problem, Problems};
use crate::document::{Num, ParamTag, RawParam};
use crate::expr::{Expr, RESERVED_NAMES};
use crate::linkage::{ParamKind, Parameter};
use std::collections::{BTreeMap, BTreeSet};

/// What expressions elsewhere in the spec are checked against: every declared parameter name,
/// and the value of every parameter that is itself valid, at the defaults.
#[derive(Debug, Default)]
pub(crate) struct ParamEnv {
    declared: Namespace,
    values: BTreeMap<String, f64>,
}

impl ParamEnv {
    pub fn is_declared(&self, name: &str) -> bool {
        self.declared.contains(name)
    }

    /// Reports the unknown names in `num` (`what`: "`mass` of body `link1`") and returns its
    /// value at the parameter defaults when every name it uses has one; a non-finite value is
    /// reported and gives `None`.
    pub fn evaluate(&self, num: &Num, what: &str, problems: &mut Problems) -> Option<f64> {
        let mut complete = true;
        for r in &num.names {
            if !self.declared.contains(&r.name) {
                problems.push(unknown(
                    r.span.clone(),
                    "parameter",
                    &r.name,
                    self.declared.names(),
                ));
                complete = false;
            } else if !self.values.contains_key(&r.name) {
                // Declared but itself invalid: already reported there.
                complete = false;
            }
        }
        if !complete {
            return None;
        }
        let v = num.expr.eval(&self.values);
        if !v.is_finite() {
            problems.push(Problem::new(
                num.span.clone(),
                format!("{what} evaluates to {v} at the parameter defaults"),
                "not a finite number",
            ));
            return None;
        }
        Some(v)
    }
}

/// The parameters in dependency order, and the environment for the rest of the spec.
pub(crate) fn check(raw: &[RawParam], problems: &mut Problems) -> (Vec<Parameter>, ParamEnv) {
    let mut env = ParamEnv::default();
    for p in raw {
        // TOML keys are unique, so parameters cannot be duplicated; only the shape of the name
        // can be wrong.
        if check_identifier(&p.name, "parameter name", problems)
            && RESERVED_NAMES.contains(&p.name.value.as_str())
        {
            problems.push(Problem::new(
                p.name.span.clone(),
                format!("`{}` is reserved in expressions", p.name.value),
                "cannot name a parameter",
            ));
        }
        env.declared.declare(&p.name, "parameter", problems);
    }

    let kinds: Vec<Option<ParamKind>> = raw.iter().map(|p| kind_of(p, problems)).collect();

    // Fixed and runtime parameters first, in spec order (the generated `Params` struct keeps
    // that order); then derived ones, each after everything it refers to.
    let mut order: Vec<usize> = (0..raw.len())
        .filter(|&i| !matches!(kinds[i], Some(ParamKind::Derived { .. })))
        .collect();
    order.extend(derived_order(raw, &kinds, problems));

    for &i in &order {
        let p = &raw[i];
        let value = match &kinds[i] {
            Some(ParamKind::Fixed { value }) => Some(*value),
            Some(ParamKind::Runtime { default, .. }) => Some(*default),
            Some(ParamKind::Derived { .. }) => p.expr.as_ref().and_then(|e| {
                // Unknown names were reported by `derived_order`; only the value matters here.
                if e.names.iter().all(|r| env.values.contains_key(&r.name)) {
                    env.evaluate(e, &format!("parameter `{}`", p.name.value), problems)
                } else {
                    None
                }
            }),
            None => None,
        };
        if let Some(v) = value {
            if positive_violated(p, &kinds[i], v, problems) {
                continue;
            }
            env.values.insert(p.name.value.clone(), v);
        }
    }

    let parameters = order
        .iter()
        .map(|&i| Parameter {
            name: raw[i].name.value.clone(),
            kind: kinds[i].clone().unwrap_or(ParamKind::Fixed { value: 0.0 }),
            unit: raw[i]
                .unit
                .as_ref()
                .map(|u| u.value.clone())
                .unwrap_or_default(),
            doc: raw[i]
                .doc
                .as_ref()
                .map(|d| d.value.clone())
                .unwrap_or_default(),
            positive: raw[i].positive.as_ref().is_some_and(|b| b.value),
        })
        .collect();
    (parameters, env)
}

/// The parameter's kind from the keys it has, reporting inconsistent combinations.
fn kind_of(p: &RawParam, problems: &mut Problems) -> Option<ParamKind> {
    let name = &p.name.value;
    let keys = &p.keys;
    let tag = match &p.kind {
        Some(k) => k.value,
        None if keys.has("kind") => return None, // an invalid word, already reported
        None if keys.has("expr") => ParamTag::Derived,
        None if keys.has("value") => ParamTag::Fixed,
        None => {
            problems.push(
                Problem::new(
                    p.header.clone(),
                    format!("parameter `{name}` needs a `value` or an `expr`"),
                    "neither is given",
                )
                .note("`value = 0.5` for a number, `expr = \"L1 / 2\"` for a derived parameter"),
            );
            return None;
        }
    };
    let at = |key: &str| keys.span(key).unwrap_or(p.header.clone());
    let mut ok = true;
    if tag != ParamTag::Runtime && keys.has("range") {
        problems.push(
            Problem::new(
                at("range"),
                format!("`range` is only for runtime parameters, and `{name}` is not one"),
                "not allowed here",
            )
            .note("add `kind = \"runtime\"` to make it settable at run time"),
        );
        ok = false;
    }
    match tag {
        ParamTag::Fixed | ParamTag::Runtime => {
            if keys.has("expr") {
                let label = if keys.has("value") {
                    "give either `value` or `expr`"
                } else {
                    "a derived parameter cannot have this kind"
                };
                problems.push(Problem::new(
                    at("expr"),
                    format!(
                        "parameter `{name}` is {} but has an `expr`",
                        if tag == ParamTag::Fixed {
                            "fixed"
                        } else {
                            "runtime"
                        }
                    ),
                    label,
                ));
                return None;
            }
            if !keys.has("value") {
                problems.push(Problem::new(
                    p.header.clone(),
                    format!("parameter `{name}` needs a `value`"),
                    "no `value` given",
                ));
                return None;
            }
            let value = p.value.as_ref()?;
            if tag == ParamTag::Fixed {
                return ok.then_some(ParamKind::Fixed { value: value.value });
            }
            let Some(range) = &p.range else {
                if !keys.has("range") {
                    problems.push(
                        Problem::new(
                            p.header.clone(),
                            format!("runtime parameter `{name}` needs a `range`"),
                            "no `range = [min, max]` given",
                        )
                        .note("the controller may only set it within this range"),
                    );
                }
                return None;
            };
            let (min, max) = (range.min.value, range.max.value);
            if min >= max {
                problems.push(Problem::new(
                    range.span.clone(),
                    format!("range of `{name}` is empty: min {min} is not below max {max}"),
                    "expected `[min, max]` with min < max",
                ));
                return None;
            }
            if !(min..=max).contains(&value.value) {
                problems.push(
                    Problem::new(
                        value.span.clone(),
                        format!(
                            "default {} of `{name}` is outside its range [{min}, {max}]",
                            value.value
                        ),
                        "outside the range",
                    )
                    .related(range.span.clone(), "the range"),
                );
                return None;
            }
            ok.then_some(ParamKind::Runtime {
                default: value.value,
                min,
                max,
            })
        }
        ParamTag::Derived => {
            if keys.has("value") {
                problems.push(Problem::new(
                    at("value"),
                    format!("derived parameter `{name}` has both `value` and `expr`"),
                    "give either `value` or `expr`",
                ));
                return None;
            }
            if !keys.has("expr") {
                problems.push(Problem::new(
                    p.header.clone(),
                    format!("derived parameter `{name}` needs an `expr`"),
                    "no `expr` given",
                ));
                return None;
            }
            let expr: Expr = p.expr.as_ref()?.expr.clone();
            ok.then_some(ParamKind::Derived { expr })
        }
    }
}

/// Reports a parameter marked `positive = true` whose value (a runtime parameter: whose whole
/// range) is not above zero.
fn positive_violated(
    p: &RawParam,
    kind: &Option<ParamKind>,
    value: f64,
    problems: &mut Problems,
) -> bool {
    if !p.positive.as_ref().is_some_and(|b| b.value) {
        return false;
    }
    let name = &p.name.value;
    match kind {
        Some(ParamKind::Runtime { min, .. }) if *min <= 0.0 => {
            let span = p
                .range
                .as_ref()
                .map(|r| r.min.span.clone())
                .unwrap_or(p.header.clone());
            problems.push(Problem::new(
                span,
                format!(
                    "runtime parameter `{name}` is marked positive but its range starts at {min}"
                ),
                "the whole range must be > 0",
            ));
            true
        }
        Some(ParamKind::Runtime { .. }) => false,
        _ if value > 0.0 => false,
        _ => {
            let span = match kind {
                Some(ParamKind::Derived { .. }) => p.expr.as_ref().map(|e| e.span.clone()),
                _ => p.value.as_ref().map(|v| v.span.clone()),
            }
            .unwrap_or(p.header.clone());
            problems.push(Problem::new(
                span,
                format!("parameter `{name}` is marked positive but is {value}"),
                "must be > 0",
            ));
            true
        }
    }
}

/// Derived parameters in an order where each comes after every parameter it refers to (depth
/// first, in spec order). Reports unknown names and cycles; parameters on a cycle are left
/// out.
fn derived_order(
    raw: &[RawParam],
    kinds: &[Option<ParamKind>],
    problems: &mut Problems,
) -> Vec<usize> {
    let index: BTreeMap<&str, usize> = raw
        .iter()
        .enumerate()
        .map(|(i, p)| (p.name.value.as_str(), i))
        .collect();
    let is_derived = |i: usize| matches!(kinds[i], Some(ParamKind::Derived { .. }));
    // Edges: derived parameter -> the derived parameters it refers to.
    let mut edges: Vec<Vec<(usize, usize)>> = vec![Vec::new(); raw.len()]; // (target, name ref)
    for (i, p) in raw.iter().enumerate() {
        if !is_derived(i) {
            continue;
        }
        let Some(e) = &p.expr else { continue };
        for (k, r) in e.names.iter().enumerate() {
            match index.get(r.name.as_str()) {
                None => problems.push(unknown(
                    r.span.clone(),
                    "parameter",
                    &r.name,
                    raw.iter().map(|p| p.name.value.as_str()),
                )),
                Some(&j) if is_derived(j) => edges[i].push((j, k)),
                Some(_) => {}
            }
        }
    }

    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Active,
        Done,
        Cyclic,
    }
    let mut mark = vec![Mark::New; raw.len()];
    let mut order = Vec::new();
    let mut reported: BTreeSet<usize> = BTreeSet::new();
    for start in 0..raw.len() {
        if !is_derived(start) || mark[start] != Mark::New {
            continue;
        }
        // Iterative depth-first search; `stack` holds (node, next edge to follow).
        let mut stack: Vec<(usize, usize)> = vec![(start, 0)];
        mark[start] = Mark::Active;
        while let Some(&mut (node, ref mut next)) = stack.last_mut() {
            if let Some(&(target, _)) = edges[node].get(*next) {
                *next += 1;
                match mark[target] {
                    Mark::New => {
                        mark[target] = Mark::Active;
                        stack.push((target, 0));
                    }
                    Mark::Active => {
                        let from = stack.iter().position(|(n, _)| *n == target).unwrap_or(0);
                        let cycle: Vec<usize> = stack[from..].iter().map(|(n, _)| *n).collect();
                        if cycle.iter().all(|c| !reported.contains(c)) {
                            report_cycle(raw, &edges, &cycle, problems);
                        }
                        reported.extend(cycle.iter().copied());
                        for c in cycle {
                            mark[c] = Mark::Cyclic;
                        }
                    }
                    Mark::Cyclic => mark[node] = Mark::Cyclic,
                    Mark::Done => {}
                }
            } else {
                stack.pop();
                if mark[node] == Mark::Active {
                    mark[node] = Mark::Done;
                    order.push(node);
                } else if let Some((parent, _)) = stack.last() {
                    // Depends on a cycle: cannot be evaluated either.
                    mark[*parent] = Mark::Cyclic;
                }
            }
        }
    }
    order
}

fn report_cycle(
    raw: &[RawParam],
    edges: &[Vec<(usize, usize)>],
    cycle: &[usize],
    problems: &mut Problems,
) {
    let names: Vec<String> = cycle
        .iter()
        .chain(cycle.first())
        .map(|&i| format!("`{}`", raw[i].name.value))
        .collect();
    // Point at the first reference along the cycle.
    let from = cycle[0];
    let to = *cycle.get(1).unwrap_or(&cycle[0]);
    let span = edges[from]
        .iter()
        .find(|(t, _)| *t == to)
        .and_then(|(_, k)| raw[from].expr.as_ref().and_then(|e| e.names.get(*k)))
        .map(|r| r.span.clone())
        .unwrap_or(raw[from].header.clone());
    let message = if cycle.len() == 1 {
        format!("parameter `{}` refers to itself", raw[from].name.value)
    } else {
        format!(
            "parameters refer to each other in a cycle: {}",
            names.join(" → ")
        )
    };
    problems.push(
        Problem::new(span, message, "this reference closes the cycle")
            .note("a derived parameter must be computable from the others"),
    );
}
