//! Every emitted function of the shipped specs against the numeric-Lagrangian baseline
//! (`crosscheck::NumericModel`: nalgebra kinematics, num-dual derivatives, numeric projection)
//! for the same quantity, at the same consistent state, measured in the same run. The README
//! tabulates the ratios; reproduce with `cargo bench -p crosscheck --bench generated_vs_numeric`.

use criterion::{Criterion, criterion_group, criterion_main};
use crosscheck::{NumericModel, StateSampler};
use model_kernel::{Linkage, TaskPoint};
use std::collections::BTreeMap;
use std::hint::black_box;

fn numeric(name: &str) -> NumericModel {
    let path = model_spec::shipped_specs_dir().join(format!("{name}.toml"));
    let linkage = model_spec::load(&path).expect("shipped spec loads");
    NumericModel::new(&linkage, &BTreeMap::new()).expect("numeric model")
}

/// Benchmarks one spec: its `Model` (`M`) and its first task point (`T`), through the kernel's
/// traits (which forward to the module's free functions).
fn bench_spec<
    M,
    T,
    const N: usize,
    const NA: usize,
    const NC: usize,
    const NL: usize,
    const D: usize,
>(
    c: &mut Criterion,
) where
    M: Linkage<N, NA, NC, NL>,
    T: TaskPoint<N, NA, D, Params = M::Params>,
{
    let name = M::NAME;
    let num = numeric(name);
    let task = num.task_index(T::NAME).expect("task point");
    let mut sampler = StateSampler::new(&num, 7).expect("sampler");
    let s = sampler.state().expect("state");
    let p = M::Params::default();
    let mut q = [0.0; N];
    q.copy_from_slice(s.q.as_slice());
    let mut qd = [0.0; N];
    qd.copy_from_slice(s.qd.as_slice());
    let mut qd_a = [0.0; NA];
    qd_a.copy_from_slice(s.qd_a.as_slice());
    let qdd_a = [0.3; NA];
    let mut qa = [0.0; NA];
    qa.copy_from_slice(&q[..NA]);
    let mut group = c.benchmark_group(name);
    group.bench_function("mass_matrix/generated", |b| {
        b.iter(|| M::mass_matrix(black_box(&p), black_box(&q)))
    });
    group.bench_function("mass_matrix/numeric", |b| {
        b.iter(|| num.mass_matrix(black_box(q.as_slice())).expect("M"))
    });
    group.bench_function("coriolis_times_qd/generated", |b| {
        b.iter(|| {
            let c = M::coriolis_matrix(black_box(&p), black_box(&q), black_box(&qd));
            let mut out = [0.0; N];
            for i in 0..N {
                for j in 0..N {
                    out[i] += c[i][j] * qd[j];
                }
            }
            out
        })
    });
    group.bench_function("coriolis_times_qd/numeric", |b| {
        b.iter(|| {
            num.coriolis_vector(black_box(&q), black_box(&qd))
                .expect("Cqd")
        })
    });
    group.bench_function("gravity_vector/generated", |b| {
        b.iter(|| M::gravity_vector(black_box(&p), black_box(&q)))
    });
    group.bench_function("gravity_vector/numeric", |b| {
        b.iter(|| num.gravity_vector(black_box(&q)).expect("G"))
    });
    group.bench_function("inverse_dynamics/generated", |b| {
        b.iter(|| {
            M::inverse_dynamics(
                black_box(&p),
                black_box(&q),
                black_box(&qd_a),
                black_box(&qdd_a),
            )
        })
    });
    group.bench_function("inverse_dynamics/numeric", |b| {
        b.iter(|| {
            num.inverse_dynamics(black_box(&q), black_box(&qd_a), black_box(&qdd_a))
                .expect("tau")
        })
    });
    group.bench_function("forward_dynamics/generated", |b| {
        b.iter(|| {
            M::forward_dynamics(
                black_box(&p),
                black_box(&q),
                black_box(&qd_a),
                black_box(&qdd_a),
            )
        })
    });
    group.bench_function("forward_dynamics/numeric", |b| {
        b.iter(|| {
            num.forward_dynamics(black_box(&q), black_box(&qd_a), black_box(&qdd_a))
                .expect("qdd")
        })
    });
    group.bench_function("kinetic_energy/generated", |b| {
        b.iter(|| M::kinetic_energy(black_box(&p), black_box(&q), black_box(&qd)))
    });
    group.bench_function("kinetic_energy/numeric", |b| {
        b.iter(|| {
            num.kinetic_energy(black_box(&q), black_box(&qd))
                .expect("K")
        })
    });
    group.bench_function("potential_energy/generated", |b| {
        b.iter(|| M::potential_energy(black_box(&p), black_box(&q)))
    });
    group.bench_function("potential_energy/numeric", |b| {
        b.iter(|| num.potential_energy(black_box(&q)).expect("V"))
    });
    group.bench_function("reduced_dynamics/generated", |b| {
        b.iter(|| M::reduced_dynamics(black_box(&p), black_box(&q), black_box(&qd_a)))
    });
    group.bench_function("reduced_dynamics/numeric", |b| {
        b.iter(|| {
            num.reduced_dynamics(black_box(&q), black_box(&qd_a))
                .expect("reduced")
        })
    });
    group.bench_function("task_position/generated", |b| {
        b.iter(|| T::position(black_box(&p), black_box(&q)))
    });
    group.bench_function("task_position/numeric", |b| {
        b.iter(|| num.task_position(task, black_box(&q)).expect("position"))
    });
    group.bench_function("task_jacobian/generated", |b| {
        b.iter(|| T::jacobian(black_box(&p), black_box(&q)))
    });
    group.bench_function("task_jacobian/numeric", |b| {
        b.iter(|| num.task_jacobian(task, black_box(&q)).expect("J"))
    });
    group.bench_function("task_jdot_qd/generated", |b| {
        b.iter(|| T::jdot_qd(black_box(&p), black_box(&q), black_box(&qd_a)))
    });
    group.bench_function("task_jdot_qd/numeric", |b| {
        b.iter(|| {
            num.task_jdot_qd(task, black_box(&q), black_box(&qd_a))
                .expect("Jdot qd")
        })
    });
    if NC > 0 {
        group.bench_function("closure_jacobian/generated", |b| {
            b.iter(|| M::closure_jacobian(black_box(&p), black_box(&q)))
        });
        group.bench_function("closure_jacobian/numeric", |b| {
            b.iter(|| num.closure_jacobian(black_box(&q)).expect("Phi_q"))
        });
        group.bench_function("closure_bias/generated", |b| {
            b.iter(|| M::closure_bias(black_box(&p), black_box(&q), black_box(&qd)))
        });
        group.bench_function("closure_bias/numeric", |b| {
            b.iter(|| {
                num.closure_bias(black_box(&q), black_box(&qd))
                    .expect("bias")
            })
        });
        group.bench_function("velocity_map/generated", |b| {
            b.iter(|| M::velocity_map(black_box(&p), black_box(&q)))
        });
        group.bench_function("velocity_map/numeric", |b| {
            b.iter(|| num.projection(black_box(&q)).expect("S"))
        });
        group.bench_function("passive_coordinates/generated", |b| {
            b.iter(|| M::passive_coordinates(black_box(&p), black_box(&qa), black_box(&q)))
        });
        group.bench_function("passive_coordinates/numeric", |b| {
            b.iter(|| {
                num.passive_coordinates(black_box(&qa), black_box(&q))
                    .expect("q")
            })
        });
        group.bench_function("constraint_forces/generated", |b| {
            b.iter(|| {
                M::constraint_forces(
                    black_box(&p),
                    black_box(&q),
                    black_box(&qd_a),
                    black_box(&qdd_a),
                )
            })
        });
        group.bench_function("constraint_forces/numeric", |b| {
            b.iter(|| {
                num.constraint_forces(black_box(&q), black_box(&qd_a), black_box(&qdd_a))
                    .expect("lambda")
            })
        });
    }
    group.finish();
}

/// The benched specs, each `spec: TaskPoint type` (the task point benched); every entry of
/// `generated::SPECS` must be listed.
macro_rules! benches {
    ($($m:ident: $point:ident;)+) => {
        fn benches(c: &mut Criterion) {
            let mut listed = [$(stringify!($m)),+];
            listed.sort();
            assert_eq!(&listed[..], &generated::SPECS[..], "benched specs vs generated::SPECS");
            $(bench_spec::<generated::$m::Model, generated::$m::$point, _, _, _, _, _>(c);)+
        }
    };
}

benches! {
    knee_5bar: FootPoint;
    knee_5bar_leg: FootPoint;
    double_pendulum: TipPoint;
    four_bar: TipPoint;
    slider_crank: TipPoint;
    serial_chain_7: TipPoint;
    spatial_arm: TipPoint;
    ur5: Tool0Point;
}

criterion_group! {
    name = generated_vs_numeric;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(std::time::Duration::from_millis(300))
        .measurement_time(std::time::Duration::from_millis(700));
    targets = benches
}
criterion_main!(generated_vs_numeric);
