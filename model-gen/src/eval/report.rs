//! How an [`Evaluation`] is shown: JSON with fixed keys for scripts and tests (`params`,
//! `coordinates`, `q`, `qd`, `M`, `h`, `G`, `tau` when an acceleration was given,
//! `closure_residual`), and an aligned table for people.

use super::Evaluation;
use serde_json::{Map, Value, json};
use std::fmt::Write;

impl Evaluation {
    /// The JSON object `model-gen eval --json` prints.
    pub fn to_json(&self) -> Value {
        let mut out = Map::new();
        out.insert("params".into(), json!(self.params));
        out.insert("coordinates".into(), json!(self.coordinates));
        out.insert("q".into(), json!(self.q));
        out.insert("qd".into(), json!(self.qd));
        out.insert("M".into(), json!(self.mass_matrix.to_nested()));
        out.insert("h".into(), json!(self.bias));
        out.insert("G".into(), json!(self.gravity));
        out.insert("friction".into(), json!(self.friction));
        out.insert("friction_tree".into(), json!(self.tree_friction));
        if let Some(tau) = &self.tau {
            out.insert("tau".into(), json!(tau));
        }
        out.insert("closure_residual".into(), json!(self.closure_residual));
        out.insert("M_tree".into(), json!(self.tree_mass_matrix.to_nested()));
        out.insert("C_qd_tree".into(), json!(self.tree_coriolis));
        out.insert("G_tree".into(), json!(self.tree_gravity));
        if let Some(qdd) = &self.qdd {
            out.insert("qdd".into(), json!(qdd));
        }
        if let Some(qdd) = &self.qdd_tree {
            out.insert("qdd_tree".into(), json!(qdd));
        }
        if let Some(lambda) = &self.lambda {
            out.insert("lambda".into(), json!(lambda));
        }
        let mut tasks = Map::new();
        for t in &self.tasks {
            tasks.insert(
                t.name.clone(),
                json!({"position": t.position, "jacobian": t.jacobian.to_nested()}),
            );
        }
        out.insert("tasks".into(), Value::Object(tasks));
        if let Some(r) = &self.regressor {
            out.insert("regressor".into(), json!(r.rows));
            let base: Vec<Value> = r
                .names
                .iter()
                .zip(&r.values)
                .map(|(name, value)| json!({"name": name, "value": value}))
                .collect();
            out.insert("base_parameters".into(), Value::Array(base));
        }
        out.insert("notes".into(), json!(self.notes));
        Value::Object(out)
    }

    /// A readable report.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let width = self
            .coordinates
            .iter()
            .map(String::len)
            .chain(["coordinate".len()])
            .max()
            .unwrap_or(0);
        let _ = writeln!(s, "{}", self.model);
        let _ = writeln!(s, "  {:<width$}  {:>14}  {:>14}", "coordinate", "q", "qd");
        for (i, name) in self.coordinates.iter().enumerate() {
            let role = if i < self.actuated {
                "actuated"
            } else {
                "passive"
            };
            let _ = writeln!(
                s,
                "  {name:<width$}  {:>14.6}  {:>14.6}  {role}",
                self.q[i], self.qd[i]
            );
        }
        let actuated = &self.coordinates[..self.actuated];
        let _ = writeln!(s, "\nreduced dynamics in ({}):", actuated.join(", "));
        let _ = writeln!(s, "  M =");
        for row in self.mass_matrix.to_nested() {
            let _ = writeln!(s, "    [{}]", numbers(&row));
        }
        let _ = writeln!(s, "  h = [{}]   Sᵀ(M Ṡq̇ + C q̇ + G)", numbers(&self.bias));
        let _ = writeln!(s, "  G = [{}]", numbers(&self.gravity));
        if self.tree_friction.iter().any(|f| *f != 0.0) {
            let _ = writeln!(
                s,
                "  friction = [{}]   Sᵀ τ_f (joint friction, included in h)",
                numbers(&self.friction)
            );
        }
        if let Some(tau) = &self.tau {
            let _ = writeln!(s, "  tau = [{}]   (M q̈ + h)", numbers(tau));
        }
        if let Some(qdd) = &self.qdd {
            let _ = writeln!(s, "  qdd = [{}]", numbers(qdd));
        }
        if let Some(qdd) = &self.qdd_tree {
            let _ = writeln!(s, "  qdd (tree) = [{}]   S q̈ + Ṡ q̇", numbers(qdd));
        }
        if let Some(lambda) = self.lambda.as_ref().filter(|l| !l.is_empty()) {
            let _ = writeln!(s, "  lambda = [{}]   closure forces", numbers(lambda));
        }
        for t in &self.tasks {
            let _ = writeln!(
                s,
                "
task point `{}`: position [{}]",
                t.name,
                numbers(&t.position)
            );
            for row in t.jacobian.to_nested() {
                let _ = writeln!(s, "    J [{}]", numbers(&row));
            }
        }
        if !self.closure_residual.is_empty() {
            let worst = self
                .closure_residual
                .iter()
                .fold(0.0f64, |m, r| m.max(r.abs()));
            let _ = writeln!(
                s,
                "\nclosures: max |Φ| = {worst:.3e} m, transmission (|normalised det Φ_p|) = {:.4}",
                self.transmission
            );
        }
        let _ = writeln!(s, "\nparameters:");
        let pw = self.params.keys().map(String::len).max().unwrap_or(0);
        for (name, value) in &self.params {
            let _ = writeln!(s, "  {name:<pw$} = {value}");
        }
        for note in &self.notes {
            let _ = writeln!(s, "\nnote: {note}");
        }
        s
    }
}

fn numbers(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:>14.6e}")).collect();
    parts.join(", ")
}
