//! The protective stop's motion: from the reference state at the stop (position, velocity,
//! acceleration of Q1, Q2) to rest along a quintic per joint, both joints over the same time so
//! the foot slows along one smooth curve, then a hold at the rest point. The deceleration is
//! bounded (1.5 |q̇0| / T for the Hermite velocity blend) and the leg is carried throughout: the
//! controller keeps its gravity-compensating feedforward and position feedback on this
//! reference, never releasing the torque.

use serde::Serialize;

use crate::model::NA;
use crate::routine::segment::QuinticSegment;

/// The shortest stop, s: even from rest the reference is ramped, never stepped.
pub const MIN_STOP_DURATION_S: f64 = 0.2;

/// Deceleration to rest, then hold.
#[derive(Debug, Clone, PartialEq)]
pub struct StopProfile {
    segments: [QuinticSegment; NA],
    t0: f64,
    duration: f64,
}

/// Position, velocity and acceleration of the actuated joints.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct JointState {
    pub q: [f64; NA],
    pub qd: [f64; NA],
    pub qdd: [f64; NA],
}

impl StopProfile {
    /// A stop starting at `t0` from `state`, decelerating by at most `max_deceleration` rad/s².
    pub fn new(t0: f64, state: JointState, max_deceleration: f64) -> Self {
        let a = if max_deceleration.is_finite() && max_deceleration > 0.0 {
            max_deceleration
        } else {
            1.0
        };
        let speed = state.qd[0].abs().max(state.qd[1].abs());
        let accel = state.qdd[0].abs().max(state.qdd[1].abs());
        let duration = (1.5 * speed / a)
            .max((accel / a).sqrt())
            .max(MIN_STOP_DURATION_S);
        let segments = std::array::from_fn(|i| {
            let (p, v, acc) = (state.q[i], state.qd[i], state.qdd[i]);
            let end = p + v * duration / 2.0 + acc * duration * duration / 12.0;
            QuinticSegment::new(t0, duration, [p, v, acc], end)
        });
        Self {
            segments,
            t0,
            duration,
        }
    }

    /// The reference at time `t` (at rest at the end point after the stop).
    pub fn at(&self, t: f64) -> JointState {
        let e = self.segments.each_ref().map(|s| s.eval(t));
        JointState {
            q: [e[0][0], e[1][0]],
            qd: [e[0][1], e[1][1]],
            qdd: [e[0][2], e[1][2]],
        }
    }

    pub fn end_time(&self) -> f64 {
        self.t0 + self.duration
    }

    /// Where the stop comes to rest.
    pub fn rest(&self) -> [f64; NA] {
        [self.segments[0].end, self.segments[1].end]
    }
}
