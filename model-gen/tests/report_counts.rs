//! The operation counts the report adds for the kernel's closed-form helpers
//! (`CIRCLE_INTERSECTION_OPS`, `WRAP_ANGLE_OPS`: the emitter's counts stop at the call) are what
//! the kernel computes: each helper is run on a number type that counts its additions,
//! multiplications, divisions and square roots.

use model_gen::report::{CIRCLE_INTERSECTION_OPS, WRAP_ANGLE_OPS};
use model_kernel::real::Real;
use std::cell::Cell;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

thread_local! {
    static COUNTS: Cell<[usize; 4]> = const { Cell::new([0; 4]) };
}

fn tally(k: usize) {
    COUNTS.with(|c| {
        let mut v = c.get();
        v[k] += 1;
        c.set(v);
    });
}

/// An f64 that counts the arithmetic done on it: [add/sub/neg, mul, div, sqrt].
#[derive(Debug, Clone, Copy, Default, PartialEq, PartialOrd)]
struct Counted(f64);

macro_rules! op {
    ($tr:ident, $f:ident, $k:expr, $o:tt) => {
        impl $tr for Counted {
            type Output = Counted;
            fn $f(self, r: Counted) -> Counted {
                tally($k);
                Counted(self.0 $o r.0)
            }
        }
    };
}
op!(Add, add, 0, +);
op!(Sub, sub, 0, -);
op!(Mul, mul, 1, *);
op!(Div, div, 2, /);

impl Neg for Counted {
    type Output = Counted;
    fn neg(self) -> Counted {
        tally(0);
        Counted(-self.0)
    }
}
impl AddAssign for Counted {
    fn add_assign(&mut self, r: Counted) {
        *self = *self + r;
    }
}
impl SubAssign for Counted {
    fn sub_assign(&mut self, r: Counted) {
        *self = *self - r;
    }
}
impl MulAssign for Counted {
    fn mul_assign(&mut self, r: Counted) {
        *self = *self * r;
    }
}

impl Real for Counted {
    const ZERO: Counted = Counted(0.0);
    const ONE: Counted = Counted(1.0);
    const TWO: Counted = Counted(2.0);
    const PI: Counted = Counted(std::f64::consts::PI);
    const SINGULAR_PIVOT: Counted = Counted(1e-12);
    const COINCIDENT_SQ: Counted = Counted(1e-24);
    const NEWTON_TOLERANCE: Counted = Counted(1e-13);
    const NEWTON_ACCEPT: Counted = Counted(1e-9);

    fn abs(self) -> Counted {
        Counted(self.0.abs())
    }
    fn sqrt(self) -> Counted {
        tally(3);
        Counted(self.0.sqrt())
    }
    fn floor(self) -> Counted {
        Counted(self.0.floor())
    }
    fn is_finite(self) -> bool {
        self.0.is_finite()
    }
    fn to_f64(self) -> f64 {
        self.0
    }
    // Not used by the helpers counted here; the emitter counts trig itself.
    fn sincos_all<const K: usize>(x: [Counted; K]) -> ([Counted; K], [Counted; K]) {
        (x.map(|v| Counted(v.0.sin())), x.map(|v| Counted(v.0.cos())))
    }
}

fn counted(f: impl FnOnce()) -> [usize; 4] {
    COUNTS.with(|c| c.set([0; 4]));
    f();
    COUNTS.with(|c| c.get())
}

#[test]
fn the_kernel_helpers_cost_what_the_report_says() {
    let c = |v: f64| Counted(v);
    let circle = counted(|| {
        let x = model_kernel::circle_intersection(
            [c(0.0), c(0.0)],
            [c(0.4), c(0.1)],
            c(0.09),
            c(0.0625),
            c(1.0),
        );
        assert!(x.is_ok());
    });
    let o = CIRCLE_INTERSECTION_OPS;
    assert_eq!(
        circle,
        [o.adds, o.muls, o.divs, o.sqrts],
        "circle_intersection"
    );
    let wrap = counted(|| {
        model_kernel::wrap_angle(c(7.0), c(0.5));
    });
    let o = WRAP_ANGLE_OPS;
    assert_eq!(wrap, [o.adds, o.muls, o.divs, o.sqrts], "wrap_angle");
}
