//! Support for the cross-checks of the generated code against the numeric reference: one
//! dynamic interface over the generated modules, generic over the kernel's traits
//! ([`adapter`]), the numeric models of the shipped specs, and the table of worst errors each
//! check prints and asserts.
//!
//! Error measures (both against the numeric reference value `b`):
//! * `entry`: max over entries of |a − b| / max(1, |b|), the acceptance measure (≤ 1e-9);
//! * `norm`: ‖a − b‖∞ / max(‖b‖∞, floor), printed alongside so small quantities (the knee's
//!   ~1e-2 kg m² masses) are seen at their own scale.

#![allow(dead_code)]

pub mod adapter;
pub mod checks;

use crosscheck::NumericModel;
use nalgebra::{DMatrix, DVector};
use std::collections::BTreeMap;

#[allow(unused_imports)]
pub use adapter::Generated;
#[allow(unused_imports)]
pub use model_kernel::ModelError;

/// The acceptance bound of every cross-checked quantity (per-entry relative, see the module
/// docs).
pub const RELATIVE: f64 = 1e-9;

/// The parsed shipped spec `name`.
pub fn linkage(name: &str) -> model_spec::Linkage {
    let path = model_spec::shipped_specs_dir().join(format!("{name}.toml"));
    model_spec::load(&path).unwrap_or_else(|e| panic!("{}", e.render()))
}

/// The numeric reference of the shipped spec `name` at its defaults, with `overrides`.
pub fn numeric(name: &str, overrides: &BTreeMap<String, f64>) -> NumericModel {
    NumericModel::new(&linkage(name), overrides).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The adapter of the shipped spec `name` (at its defaults); panics, naming the spec, when the
/// adapter table does not list it.
pub fn adapter_of(name: &str) -> Box<dyn Generated> {
    adapter::by_name(name).unwrap_or_else(|| {
        panic!("shipped spec {name} has no adapter: add it to the `shipped!` table in adapter.rs")
    })
}

/// Every shipped spec (`generated::SPECS`) with its generated module (at the spec defaults).
pub fn shipped() -> Vec<Box<dyn Generated>> {
    generated::SPECS
        .iter()
        .map(|name| adapter_of(name))
        .collect()
}

/// max over entries of |a − b| / max(1, |b|).
pub fn entry_error(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "length mismatch");
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let e = (x - y).abs() / y.abs().max(1.0);
            if e.is_nan() { f64::INFINITY } else { e }
        })
        .fold(0.0, f64::max)
}

/// ‖a − b‖∞ / max(‖b‖∞, floor).
pub fn norm_error(a: &[f64], b: &[f64], floor: f64) -> f64 {
    assert_eq!(a.len(), b.len(), "length mismatch");
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(floor);
    let e = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / scale;
    if e.is_nan() { f64::INFINITY } else { e }
}

/// Worst errors of one spec, per quantity, in the order first recorded.
#[derive(Debug, Default)]
pub struct Table {
    pub spec: String,
    rows: Vec<Row>,
    index: BTreeMap<String, usize>,
}

#[derive(Debug, Clone)]
struct Row {
    what: String,
    /// Worst per-entry relative error (or the figure itself for `figure` rows).
    entry: f64,
    /// Worst norm-relative error (NaN for `figure` rows).
    norm: f64,
    /// The bound `entry` must stay within.
    bound: f64,
    samples: usize,
}

impl Table {
    pub fn new(spec: &str) -> Table {
        Table {
            spec: spec.to_string(),
            ..Table::default()
        }
    }

    fn row(&mut self, what: &str, bound: f64) -> &mut Row {
        let i = *self.index.entry(what.to_string()).or_insert_with(|| {
            self.rows.push(Row {
                what: what.to_string(),
                entry: 0.0,
                norm: 0.0,
                bound,
                samples: 0,
            });
            self.rows.len() - 1
        });
        &mut self.rows[i]
    }

    /// Records generated `a` against reference `b` (flattened in any consistent order).
    pub fn compare(&mut self, what: &str, a: &[f64], b: &[f64], floor: f64) {
        let (e, n) = (entry_error(a, b), norm_error(a, b, floor));
        let row = self.row(what, RELATIVE);
        row.entry = row.entry.max(e);
        row.norm = row.norm.max(n);
        row.samples += 1;
    }

    pub fn compare_m(&mut self, what: &str, a: &DMatrix<f64>, b: &DMatrix<f64>, floor: f64) {
        assert_eq!(
            a.shape(),
            b.shape(),
            "{}: {what}: shape mismatch",
            self.spec
        );
        self.compare(what, a.as_slice(), b.as_slice(), floor);
    }

    pub fn compare_v(&mut self, what: &str, a: &DVector<f64>, b: &DVector<f64>, floor: f64) {
        self.compare(what, a.as_slice(), b.as_slice(), floor);
    }

    pub fn compare_s(&mut self, what: &str, a: f64, b: f64, floor: f64) {
        self.compare(what, &[a], &[b], floor);
    }

    /// Records a figure that must stay at most `bound` (a residual, an identity's defect).
    pub fn figure(&mut self, what: &str, value: f64, bound: f64) {
        let v = if value.is_nan() { f64::INFINITY } else { value };
        let row = self.row(what, bound);
        row.entry = row.entry.max(v);
        row.norm = f64::NAN;
        row.samples += 1;
    }

    /// Records a figure that must stay at least `bound` (stored negated, printed as is).
    pub fn figure_min(&mut self, what: &str, value: f64, bound: f64) {
        let v = if value.is_nan() {
            f64::NEG_INFINITY
        } else {
            value
        };
        let row = self.row(what, -bound);
        if row.samples == 0 {
            row.entry = -v;
        } else {
            row.entry = row.entry.max(-v);
        }
        row.norm = f64::NEG_INFINITY;
        row.samples += 1;
    }

    /// Folds another table's worst values into this one.
    pub fn merge(&mut self, other: &Table) {
        for r in &other.rows {
            let row = self.row(&r.what, r.bound);
            if row.samples == 0 {
                row.entry = r.entry;
                row.norm = r.norm;
            } else {
                row.entry = row.entry.max(r.entry);
                if !(row.norm.is_nan() || row.norm == f64::NEG_INFINITY) {
                    row.norm = row.norm.max(r.norm);
                }
            }
            row.samples += r.samples;
        }
    }

    /// Every row outside its bound, described.
    pub fn violations(&self) -> Vec<String> {
        self.rows
            .iter()
            .filter(|r| r.entry.is_nan() || r.entry > r.bound)
            .map(|r| {
                if r.norm == f64::NEG_INFINITY {
                    format!("{} = {:e} below {:e}", r.what, -r.entry, -r.bound)
                } else {
                    format!("{} = {:e} exceeds {:e}", r.what, r.entry, r.bound)
                }
            })
            .collect()
    }

    /// Prints the table and asserts every row within its bound.
    pub fn assert_within(&self) {
        eprintln!("--- {} (worst over all samples)", self.spec);
        eprintln!(
            "  {:<46} {:>10} {:>10} {:>9} {:>7}",
            "quantity", "entry-rel", "norm-rel", "bound", "samples"
        );
        for r in &self.rows {
            if r.norm == f64::NEG_INFINITY {
                eprintln!(
                    "  {:<46} {:>10.2e} {:>10} {:>9.0e} {:>7}  (min)",
                    r.what, -r.entry, "", -r.bound, r.samples
                );
            } else if r.norm.is_nan() {
                eprintln!(
                    "  {:<46} {:>10.2e} {:>10} {:>9.0e} {:>7}",
                    r.what, r.entry, "", r.bound, r.samples
                );
            } else {
                eprintln!(
                    "  {:<46} {:>10.2e} {:>10.2e} {:>9.0e} {:>7}",
                    r.what, r.entry, r.norm, r.bound, r.samples
                );
            }
        }
        let failed = self.violations();
        assert!(failed.is_empty(), "{}: {}", self.spec, failed.join("; "));
    }
}
