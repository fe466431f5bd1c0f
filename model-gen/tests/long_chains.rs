//! Long chains take the factored path (more joints than `EXPANDED_UP_TO`): M from the
//! composite-rigid-body pass, C from the Christoffel symbols of the unexpanded Jacobian form.
//! Both are checked here against an independent numeric model of the same planar chain,
//! written out by hand below (absolute angles, Jacobian columns, Σ mJᵀJ + I_zz JωᵀJω) and
//! differentiated with dual numbers: M itself, C + Cᵀ = Ṁ, and C q̇ = Ṁ q̇ − ½ ∂(q̇ᵀMq̇)/∂q.

use model_gen::mechanics::{EXPANDED_UP_TO, Model};
use num_dual::{Dual64, DualNum as _};
use std::collections::HashMap;
use std::fmt::Write as _;

fn length(i: usize) -> f64 {
    0.3 * 0.95f64.powi(i as i32 - 1)
}

fn mass(i: usize) -> f64 {
    2.0 * 0.93f64.powi(i as i32 - 1)
}

/// A planar chain of `n` revolutes: link i a uniform bar of length L_i and mass m_i.
fn chain_spec(n: usize) -> String {
    let mut s = format!(
        "[model]\nname = \"chain_{n}\"\ndescription = \"{n}-link chain\"\nkind = \"planar\"\ngravity = [0.0, \"-g\"]\n\n[parameters.g]\nvalue = 9.81\nunit = \"m/s^2\"\n\n"
    );
    for i in 1..=n {
        let _ = write!(
            s,
            "[parameters.L{i}]\nvalue = {}\nunit = \"m\"\npositive = true\n\n[parameters.m{i}]\nvalue = {}\nunit = \"kg\"\npositive = true\n\n",
            length(i),
            mass(i)
        );
        let _ = write!(
            s,
            "[[bodies]]\nname = \"link{i}\"\nmass = \"m{i}\"\ncom = [\"L{i} / 2\", 0.0]\ninertia = \"m{i} * L{i}^2 / 12\"\n\n"
        );
        let (parent, origin) = match i {
            1 => ("ground".to_string(), "[0.0, 0.0]".to_string()),
            _ => (format!("link{}", i - 1), format!("[\"L{}\", 0.0]", i - 1)),
        };
        let _ = write!(
            s,
            "[[joints]]\ncoordinate = \"q{i}\"\ntype = \"revolute\"\nparent = \"{parent}\"\nchild = \"link{i}\"\norigin = {origin}\nactuated = true\n\n"
        );
    }
    s
}

/// The chain's mass matrix, by hand: absolute angle θ_i = q_1 + … + q_i, centre of mass
/// Σ_{k<i} L_k e(θ_k) + L_i/2 e(θ_i), its Jacobian columns, and Σ m JᵀJ + I_zz JωᵀJω.
fn numeric_mass(q: &[Dual64]) -> Vec<Vec<Dual64>> {
    type D = Dual64;
    let n = q.len();
    let mut theta = Vec::with_capacity(n);
    let mut acc = D::from(0.0);
    for qi in q {
        acc += *qi;
        theta.push(acc);
    }
    let mut m = vec![vec![D::from(0.0); n]; n];
    for b in 0..n {
        let (li, mi) = (length(b + 1), mass(b + 1));
        // Column j of the centre's Jacobian: the links from j to b-1 whole, link b half.
        let column = |j: usize| -> (D, D) {
            let mut x = D::from(0.0);
            let mut y = D::from(0.0);
            for (k, t) in theta.iter().enumerate().take(b).skip(j) {
                x -= t.sin() * length(k + 1);
                y += t.cos() * length(k + 1);
            }
            x -= theta[b].sin() * (li / 2.0);
            y += theta[b].cos() * (li / 2.0);
            (x, y)
        };
        let cols: Vec<(D, D)> = (0..=b).map(column).collect();
        let izz = mi * li * li / 12.0;
        for i in 0..=b {
            for j in 0..=b {
                let dot = cols[i].0 * cols[j].0 + cols[i].1 * cols[j].1;
                m[i][j] += dot * mi + izz;
            }
        }
    }
    m
}

fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn long_chains_match_an_independent_numeric_model() {
    for n in [EXPANDED_UP_TO + 1, 12] {
        let linkage =
            model_spec::parse_str(&chain_spec(n), "chain.toml").unwrap_or_else(|d| panic!("{d}"));
        let model = Model::derive(&linkage).expect("derives");
        assert!(
            model.arena.keep_factored,
            "{n} links should take the factored path"
        );
        let d = &model.dynamics;
        let mut seed = 0x1234_5678_u64 + n as u64;
        let mut worst: f64 = 0.0;
        for _ in 0..20 {
            let q: Vec<f64> = (0..n).map(|_| -3.0 + 6.0 * splitmix(&mut seed)).collect();
            let qd: Vec<f64> = (0..n).map(|_| -2.0 + 4.0 * splitmix(&mut seed)).collect();
            let mut values: HashMap<String, f64> = HashMap::new();
            values.insert("g".into(), 9.81);
            for i in 1..=n {
                values.insert(format!("L{i}"), length(i));
                values.insert(format!("m{i}"), mass(i));
                values.insert(format!("q{i}"), q[i - 1]);
                values.insert(format!("q{i}_dot"), qd[i - 1]);
            }
            let eval = |e| model.arena.eval_f64(e, &values).expect("evaluates");
            let ms: Vec<Vec<f64>> = (0..n)
                .map(|i| (0..n).map(|j| eval(d.mass_matrix[i][j])).collect())
                .collect();
            let cs: Vec<Vec<f64>> = (0..n)
                .map(|i| (0..n).map(|j| eval(d.coriolis[i][j])).collect())
                .collect();
            // Independent: M, Ṁ along q̇ and ∂M/∂q_k, by dual numbers.
            let along = |dir: &[f64]| -> Vec<Vec<Dual64>> {
                let qq: Vec<Dual64> = (0..n).map(|i| Dual64::new(q[i], dir[i])).collect();
                numeric_mass(&qq)
            };
            let mdot = along(&qd);
            let scale = ms.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
            for i in 0..n {
                for j in 0..n {
                    worst = worst.max((ms[i][j] - mdot[i][j].re).abs() / scale);
                    let skew = cs[i][j] + cs[j][i] - mdot[i][j].eps;
                    worst = worst.max(skew.abs() / scale);
                }
            }
            let mdq: Vec<f64> = (0..n)
                .map(|i| (0..n).map(|j| mdot[i][j].eps * qd[j]).sum())
                .collect();
            for k in 0..n {
                let mut e = vec![0.0; n];
                e[k] = 1.0;
                let dm = along(&e);
                let quad: f64 = (0..n)
                    .flat_map(|i| (0..n).map(move |j| (i, j)))
                    .map(|(i, j)| qd[i] * dm[i][j].eps * qd[j])
                    .sum();
                let h = mdq[k] - 0.5 * quad;
                let cq: f64 = (0..n).map(|j| cs[k][j] * qd[j]).sum();
                worst = worst.max((cq - h).abs() / scale);
            }
        }
        assert!(
            worst < 1e-12,
            "{n} links: worst relative disagreement {worst:e}"
        );
    }
}

/// The composite-rigid-body pass on spatial mechanisms (full inertia tensors rotated into the
/// world, skewed and prismatic-free axes), which the long planar chains above do not reach:
/// on the shipped spatial specs it must give the M of the Jacobian form they are derived with.
#[test]
fn composite_pass_matches_the_jacobian_form_on_spatial_specs() {
    for name in ["spatial_arm", "ur5"] {
        let path = model_spec::shipped_specs_dir().join(format!("{name}.toml"));
        let linkage = model_spec::load(&path).unwrap_or_else(|e| panic!("{}", e.render()));
        let mut model = Model::derive(&linkage).expect("derives");
        let (coords, tree, com) = (
            model.coordinates.clone(),
            model.tree.clone(),
            model.dynamics.com.clone(),
        );
        let crba = model_gen::mechanics::crba::mass_matrix(
            &mut model.arena,
            &linkage,
            &coords,
            &tree,
            &com,
        );
        let values = linkage
            .parameter_values(&Default::default())
            .expect("defaults");
        let mut seed = 0xc0ffee_u64;
        for _ in 0..10 {
            let mut env: HashMap<String, f64> = values.clone().into_iter().collect();
            for c in &coords {
                env.insert(c.name.clone(), -3.0 + 6.0 * splitmix(&mut seed));
            }
            for (i, (row, crba_row)) in model.dynamics.mass_matrix.iter().zip(&crba).enumerate() {
                for (j, (m, c)) in row.iter().zip(crba_row).enumerate() {
                    let want = model.arena.eval_f64(*m, &env).expect("evaluates");
                    let got = model.arena.eval_f64(*c, &env).expect("evaluates");
                    assert!(
                        (got - want).abs() < 1e-12 * (1.0 + want.abs()),
                        "{name} M[{i}][{j}]: composite {got} vs Jacobian form {want}"
                    );
                }
            }
        }
    }
}
