//! Benchmarks of the generator: the symbolic engine on a representative derivation (the 7-link
//! chain's Lagrangian: kinetic energy and its derivatives), the whole mechanics derivation, and
//! generation (parse, derive, emit, format) of every shipped spec. Op counts of the emitted
//! functions are printed once, so that a change in cost shows next to a change in time.
//!
//! Run: `cargo bench -p model-gen --bench engine`.

use criterion::{Criterion, criterion_group, criterion_main};
use model_gen::emit::rust::{generate, op_counts};
use model_gen::mechanics::Model;
use model_gen::sym::{Arena, SymbolKind};
use std::hint::black_box;

fn load(name: &str) -> model_spec::Linkage {
    let path = model_spec::shipped_specs_dir().join(format!("{name}.toml"));
    model_spec::load(&path).expect("shipped spec loads")
}

/// K of a planar serial chain of `n` links, then ∂K/∂q̇_i and ∂K/∂q_i for every i.
fn chain_lagrangian(n: usize) -> usize {
    let mut a = Arena::new();
    let q: Vec<_> = (0..n)
        .map(|i| a.declare(&format!("q{i}"), SymbolKind::Coordinate(i)))
        .collect();
    let qd: Vec<_> = (0..n)
        .map(|i| a.declare(&format!("qd{i}"), SymbolKind::Velocity(i)))
        .collect();
    let mut angle = a.zero();
    let (mut x, mut y) = (a.zero(), a.zero());
    let mut ke_terms = Vec::new();
    for i in 0..n {
        let qi = a.sym(q[i]);
        angle = a.add2(angle, qi);
        let l = a.var(&format!("L{i}"), SymbolKind::Parameter);
        let m = a.var(&format!("m{i}"), SymbolKind::Parameter);
        let (c, s) = (a.cos(angle), a.sin(angle));
        let (dx, dy) = (a.mul2(l, c), a.mul2(l, s));
        x = a.add2(x, dx);
        y = a.add2(y, dy);
        let mut vx = Vec::new();
        let mut vy = Vec::new();
        for j in 0..=i {
            let v = a.sym(qd[j]);
            let ddx = a.diff(x, q[j]);
            let ddy = a.diff(y, q[j]);
            vx.push(a.mul2(ddx, v));
            vy.push(a.mul2(ddy, v));
        }
        let (vx, vy) = (a.add(&vx), a.add(&vy));
        let (vx2, vy2) = (a.pow(vx, 2), a.pow(vy, 2));
        let v2 = a.add2(vx2, vy2);
        let half = a.rational(1, 2);
        ke_terms.push(a.mul(&[half, m, v2]));
    }
    let ke = a.add(&ke_terms);
    let ke = a.expand(ke);
    let mut total = 0;
    for i in 0..n {
        let d1 = a.diff(ke, qd[i]);
        let d2 = a.diff(ke, q[i]);
        total += a.tree_size(d1) as usize + a.tree_size(d2) as usize;
    }
    total + a.len()
}

fn benches(c: &mut Criterion) {
    let specs: Vec<model_spec::Linkage> = model_spec::shipped_specs()
        .iter()
        .map(|p| model_spec::load(p).expect("loads"))
        .collect();
    println!("emitted op counts (add/mul/div/trig/sqrt):");
    for l in &specs {
        let model = Model::derive(l).expect("derives");
        for (name, counts) in op_counts(&model).expect("emits") {
            println!("  {}::{name}: {counts} (total {})", l.name, counts.total());
        }
    }
    c.bench_function("engine/serial_chain_7_lagrangian", |b| {
        b.iter(|| black_box(chain_lagrangian(black_box(7))))
    });
    let chain = load("serial_chain_7");
    c.bench_function("mechanics/derive_serial_chain_7", |b| {
        b.iter(|| Model::derive(black_box(&chain)).expect("derives"))
    });
    c.bench_function("generate/all_shipped_specs", |b| {
        b.iter(|| {
            for l in &specs {
                let model = Model::derive(l).expect("derives");
                black_box(generate(&model).expect("emits"));
            }
        })
    });
    for l in &specs {
        c.bench_function(&format!("generate/{}", l.name), |b| {
            b.iter(|| black_box(generate(&Model::derive(l).expect("derives")).expect("emits")))
        });
    }
}

criterion_group! {
    name = engine;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(3));
    targets = benches
}
criterion_main!(engine);
