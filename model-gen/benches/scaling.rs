//! How the generator's cost grows: generation time and emitted op counts of planar serial
//! chains of 2–20 links (specs built in memory, the same shape as `serial_chain_7.toml`) and of
//! the shipped spatial arm. Prints a table per chain length — derive and emit time (one run
//! each), op counts of M, C (Christoffel), G and of the fused inverse dynamics — then times
//! generation of 2–12 links with criterion.
//!
//! Run: `cargo bench -p model-gen --bench scaling`.

use criterion::{Criterion, criterion_group, criterion_main};
use model_gen::emit::rust::{generate, op_counts};
use model_gen::mechanics::Model;
use std::fmt::Write as _;
use std::hint::black_box;

/// A planar serial chain of `n` actuated revolutes, uniform bars of decreasing length.
fn chain_spec(n: usize) -> String {
    let mut s = format!(
        "[model]\nname = \"chain_{n}\"\ndescription = \"{n}-link planar serial chain\"\nkind = \"planar\"\ngravity = [0.0, \"-g\"]\n\n[parameters.g]\nvalue = 9.81\nunit = \"m/s^2\"\n\n"
    );
    for i in 1..=n {
        let l = 0.3 * 0.95f64.powi(i as i32 - 1);
        let m = 2.0 * 0.93f64.powi(i as i32 - 1);
        let _ = write!(
            s,
            "[parameters.L{i}]\nvalue = {l}\nunit = \"m\"\npositive = true\n\n[parameters.m{i}]\nvalue = {m}\nunit = \"kg\"\npositive = true\n\n"
        );
    }
    for i in 1..=n {
        let _ = write!(
            s,
            "[[bodies]]\nname = \"link{i}\"\nmass = \"m{i}\"\ncom = [\"L{i} / 2\", 0.0]\ninertia = \"m{i} * L{i}^2 / 12\"\npoints = {{ tip = [\"L{i}\", 0.0] }}\n\n"
        );
    }
    for i in 1..=n {
        let (parent, origin) = if i == 1 {
            ("ground".to_string(), "[0.0, 0.0]".to_string())
        } else {
            (format!("link{}", i - 1), format!("[\"L{}\", 0.0]", i - 1))
        };
        let _ = write!(
            s,
            "[[joints]]\ncoordinate = \"q{i}\"\ntype = \"revolute\"\nparent = \"{parent}\"\nchild = \"link{i}\"\norigin = {origin}\nactuated = true\n\n"
        );
    }
    s
}

fn model_of(n: usize) -> Model {
    let src = chain_spec(n);
    let linkage =
        model_spec::parse_str(&src, &format!("chain_{n}.toml")).unwrap_or_else(|d| panic!("{d}"));
    Model::derive(&linkage).expect("derives")
}

fn benches(c: &mut Criterion) {
    println!(
        "links | derive ms | emit ms | mass_matrix | coriolis_matrix | gravity_vector | inverse_dynamics"
    );
    for n in (2..=20).step_by(2) {
        let start = std::time::Instant::now();
        let model = model_of(n);
        let derived = start.elapsed();
        let counts = op_counts(&model).expect("emits");
        let emitted = start.elapsed() - derived;
        let get = |f: &str| {
            counts
                .iter()
                .find(|(name, _)| name == f)
                .map(|(_, c)| c.total())
                .unwrap_or(0)
        };
        let (m, cc, g, id) = (
            get("mass_matrix"),
            get("coriolis_matrix"),
            get("gravity_vector"),
            get("inverse_dynamics"),
        );
        println!(
            "{n:5} | {:9.0} | {:7.0} | {m:11} | {cc:15} | {g:14} | {id:16}",
            derived.as_secs_f64() * 1e3,
            emitted.as_secs_f64() * 1e3,
        );
    }
    let mut group = c.benchmark_group("generate_chain");
    group.sample_size(10);
    for n in [2usize, 4, 6, 8, 10, 12] {
        let src = chain_spec(n);
        group.bench_function(format!("{n}_links"), |b| {
            b.iter(|| {
                let linkage = model_spec::parse_str(black_box(&src), "chain.toml").expect("parses");
                black_box(generate(&Model::derive(&linkage).expect("derives")).expect("emits"))
            })
        });
    }
    group.finish();
    let arm =
        model_spec::load(&model_spec::shipped_specs_dir().join("spatial_arm.toml")).expect("loads");
    let counts = op_counts(&Model::derive(&arm).expect("derives")).expect("emits");
    for (name, c) in &counts {
        if [
            "mass_matrix",
            "coriolis_matrix",
            "gravity_vector",
            "inverse_dynamics",
        ]
        .contains(&name.as_str())
        {
            println!("spatial_arm {name}: {c} (total {})", c.total());
        }
    }
    c.bench_function("generate_spatial_arm", |b| {
        b.iter(|| black_box(generate(&Model::derive(&arm).expect("derives")).expect("emits")))
    });
}

criterion_group! {
    name = scaling;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(3));
    targets = benches
}
criterion_main!(scaling);
