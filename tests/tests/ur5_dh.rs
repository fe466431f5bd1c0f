//! The shipped UR5 (`model-spec/specs/ur5.toml`, built in ur_description's link frames) against
//! Universal Robots' own kinematics: the standard Denavit–Hartenberg chain of UR's published
//! table, T = Π Rz(θᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ), from the controller's Base frame to the flange. The
//! generated flange position (`tool0`) must equal the DH chain's at random joint angles, and
//! the well-known zero pose (a2 + a3, −(d4 + d6), d1 − d5).

use generated::ur5;
use nalgebra::{Matrix4, Vector4};

/// UR5 DH table (UR's "DH parameters for calculations of kinematics and dynamics"): d, a, α.
const D: [f64; 6] = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
const A: [f64; 6] = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
const ALPHA: [f64; 6] = [
    std::f64::consts::FRAC_PI_2,
    0.0,
    0.0,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    0.0,
];

fn dh(theta: f64, d: f64, a: f64, alpha: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    Matrix4::new(
        ct,
        -st * ca,
        st * sa,
        a * ct,
        st,
        ct * ca,
        -ct * sa,
        a * st,
        0.0,
        sa,
        ca,
        d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

fn flange(q: &[f64; 6]) -> [f64; 3] {
    let t = (0..6).fold(Matrix4::identity(), |t, i| {
        t * dh(q[i], D[i], A[i], ALPHA[i])
    });
    let p = t * Vector4::new(0.0, 0.0, 0.0, 1.0);
    [p[0], p[1], p[2]]
}

#[test]
fn the_flange_follows_urs_dh_table() {
    let p = ur5::Params::default();
    let zero = ur5::tool0_position(&p, &[0.0; 6]);
    let want = [A[1] + A[2], -(D[3] + D[5]), D[0] - D[4]];
    for k in 0..3 {
        assert!(
            (zero[k] - want[k]).abs() < 1e-12,
            "zero pose {zero:?} vs {want:?}"
        );
    }
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut worst = 0.0_f64;
    for _ in 0..1000 {
        let q: [f64; 6] = std::array::from_fn(|i| {
            let (lo, hi) = ur5::JOINT_LIMITS[i];
            lo + (hi - lo) * next()
        });
        let got = ur5::tool0_position(&p, &q);
        let want = flange(&q);
        for k in 0..3 {
            worst = worst.max((got[k] - want[k]).abs());
        }
    }
    assert!(
        worst < 1e-12,
        "flange position differs from the DH chain by {worst:e} m"
    );
}
