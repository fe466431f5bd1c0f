//! The C ABI of the Pinocchio anchor (`../run.sh`): `inverse_dynamics`, `mass_matrix` and
//! `forward_dynamics` of `generated::{ur5, spatial_arm, serial_chain_7}` at their default
//! parameters, as `<spec>_<function>`. Every array is `f64`, `q`/`qd`/`qdd`/`tau` of N entries
//! (all three arms are serial: N = NA, model order = spec order), the mass matrix N × N row-major.
//! The functions return 0, or 1 on a `ModelError` (the outputs are then NaN).
#![no_std]

#[cfg(not(test))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {}
}

macro_rules! arm {
    ($m:ident, $id:ident, $mm:ident, $fd:ident, $n:ident) => {
        /// Tree coordinates of the arm.
        #[unsafe(no_mangle)]
        pub extern "C" fn $n() -> usize {
            generated::$m::N
        }

        /// τ = inverse_dynamics(q, q̇, q̈).
        ///
        /// # Safety
        /// Every pointer must be valid for N `f64`s.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $id(
            q: *const f64,
            qd: *const f64,
            qdd: *const f64,
            tau: *mut f64,
        ) -> i32 {
            use generated::$m as g;
            let (q, qd, qdd, tau) = unsafe {
                (
                    &*(q as *const [f64; g::N]),
                    &*(qd as *const [f64; g::NA]),
                    &*(qdd as *const [f64; g::NA]),
                    &mut *(tau as *mut [f64; g::NA]),
                )
            };
            match g::inverse_dynamics(&g::Params::default(), q, qd, qdd) {
                Ok(t) => {
                    *tau = t;
                    0
                }
                Err(_) => {
                    *tau = [f64::NAN; g::NA];
                    1
                }
            }
        }

        /// M = mass_matrix(q), row-major.
        ///
        /// # Safety
        /// `q` must be valid for N `f64`s, `m` for N × N.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $mm(q: *const f64, m: *mut f64) {
            use generated::$m as g;
            let (q, m) = unsafe {
                (
                    &*(q as *const [f64; g::N]),
                    &mut *(m as *mut [[f64; g::N]; g::N]),
                )
            };
            *m = g::mass_matrix(&g::Params::default(), q);
        }

        /// q̈ = forward_dynamics(q, q̇, τ).
        ///
        /// # Safety
        /// Every pointer must be valid for N `f64`s.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fd(
            q: *const f64,
            qd: *const f64,
            tau: *const f64,
            qdd: *mut f64,
        ) -> i32 {
            use generated::$m as g;
            let (q, qd, tau, qdd) = unsafe {
                (
                    &*(q as *const [f64; g::N]),
                    &*(qd as *const [f64; g::NA]),
                    &*(tau as *const [f64; g::NA]),
                    &mut *(qdd as *mut [f64; g::NA]),
                )
            };
            match g::forward_dynamics(&g::Params::default(), q, qd, tau) {
                Ok(a) => {
                    *qdd = a;
                    0
                }
                Err(_) => {
                    *qdd = [f64::NAN; g::NA];
                    1
                }
            }
        }
    };
}

arm!(
    ur5,
    ur5_inverse_dynamics,
    ur5_mass_matrix,
    ur5_forward_dynamics,
    ur5_n
);
arm!(
    spatial_arm,
    spatial_arm_inverse_dynamics,
    spatial_arm_mass_matrix,
    spatial_arm_forward_dynamics,
    spatial_arm_n
);
arm!(
    serial_chain_7,
    serial_chain_7_inverse_dynamics,
    serial_chain_7_mass_matrix,
    serial_chain_7_forward_dynamics,
    serial_chain_7_n
);
