//! Quintic segments of the path coordinate and the rules that time them.
//!
//! A segment starts in any state (s, ṡ, s̈) and ends at rest (ṡ = s̈ = 0), so consecutive
//! segments and pauses join with continuous position, velocity and acceleration. Rest-to-rest
//! segments are minimum-jerk (s(u) = 10u³ − 15u⁴ + 6u⁵); their joint-space profile scales as 1/T
//! in velocity and 1/T² in acceleration, so the duration that makes the peak joint speed equal
//! the set speed, stretched if the acceleration limit needs more, is found in closed form once
//! the peaks of the unit-time profile are known. Peaks are located on a grid and refined by
//! golden-section search around every local maximum, so they are exact to rounding.

use super::path::JointPath;

/// Joint-space limits, applied to both joints: rad/s and rad/s².
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MotionLimits {
    pub speed: f64,
    pub acceleration: f64,
}

/// Relative slack on limit checks: only rounding may exceed a limit.
const LIMIT_SLACK: f64 = 1e-9;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct QuinticSegment {
    pub t0: f64,
    pub duration: f64,
    /// (s, ṡ, s̈) at `t0`.
    pub start: [f64; 3],
    /// Position at `t0 + duration`, reached at rest.
    pub end: f64,
    /// p(u) = Σ c_i uⁱ for u = (t − t0) / duration.
    coeffs: [f64; 6],
}

impl QuinticSegment {
    /// The quintic from `start` to rest at `end` in `duration` (> 0) seconds.
    pub fn new(t0: f64, duration: f64, start: [f64; 3], end: f64) -> Self {
        let [p0, v0, a0] = start;
        let (v, a, d) = (v0 * duration, a0 * duration * duration, end - p0);
        let coeffs = [
            p0,
            v,
            0.5 * a,
            10.0 * d - 6.0 * v - 1.5 * a,
            -15.0 * d + 8.0 * v + 1.5 * a,
            6.0 * d - 3.0 * v - 0.5 * a,
        ];
        Self {
            t0,
            duration,
            start,
            end,
            coeffs,
        }
    }

    pub fn end_time(&self) -> f64 {
        self.t0 + self.duration
    }

    /// (p, dp/du, d²p/du²) at u ∈ [0, 1].
    fn unit(&self, u: f64) -> [f64; 3] {
        let c = &self.coeffs;
        let p = c[0] + u * (c[1] + u * (c[2] + u * (c[3] + u * (c[4] + u * c[5]))));
        let dp = c[1] + u * (2.0 * c[2] + u * (3.0 * c[3] + u * (4.0 * c[4] + u * 5.0 * c[5])));
        let d2p = 2.0 * c[2] + u * (6.0 * c[3] + u * (12.0 * c[4] + u * 20.0 * c[5]));
        [p, dp, d2p]
    }

    /// (s, ṡ, s̈) at time t: the exact start state before the segment, the exact end at rest
    /// after it.
    pub fn eval(&self, t: f64) -> [f64; 3] {
        let u = (t - self.t0) / self.duration;
        if u <= 0.0 {
            return self.start;
        }
        if u >= 1.0 {
            return [self.end, 0.0, 0.0];
        }
        let [p, dp, d2p] = self.unit(u);
        [p, dp / self.duration, d2p / (self.duration * self.duration)]
    }

    /// Peak joint speed and acceleration over the segment.
    pub fn joint_peaks(&self, path: &JointPath) -> (f64, f64) {
        let t = self.duration;
        let speed = peak(|u| {
            let [p, dp, d2p] = self.unit(u);
            let m = path.joint_motion(p, dp / t, d2p / (t * t));
            m.velocity[0].abs().max(m.velocity[1].abs())
        });
        let acceleration = peak(|u| {
            let [p, dp, d2p] = self.unit(u);
            let m = path.joint_motion(p, dp / t, d2p / (t * t));
            m.acceleration[0].abs().max(m.acceleration[1].abs())
        });
        (speed, acceleration)
    }

    fn within(&self, path: &JointPath, limits: MotionLimits) -> bool {
        let (speed, acceleration) = self.joint_peaks(path);
        speed <= limits.speed * (1.0 + LIMIT_SLACK)
            && acceleration <= limits.acceleration * (1.0 + LIMIT_SLACK)
    }
}

/// The rest-to-rest minimum-jerk segment from `from` to `to` starting at `t0`, timed so that the
/// peak joint speed equals the speed limit, stretched if the acceleration limit needs it.
/// `None` when there is nothing to move.
pub(crate) fn rest_to_rest(
    path: &JointPath,
    t0: f64,
    from: f64,
    to: f64,
    limits: MotionLimits,
) -> Option<QuinticSegment> {
    if from == to {
        return None;
    }
    let unit = QuinticSegment::new(0.0, 1.0, [from, 0.0, 0.0], to);
    let (speed_1, acceleration_1) = unit.joint_peaks(path);
    let duration = (speed_1 / limits.speed).max((acceleration_1 / limits.acceleration).sqrt());
    Some(QuinticSegment::new(t0, duration, [from, 0.0, 0.0], to))
}

/// The shortest braking segment from `state` (moving) to rest within the limits, or `None` if
/// none shorter than `max_duration` exists. Its velocity is the cubic Hermite blend from ṡ0 with
/// slope s̈0 down to zero, which fixes the stopping point at s0 + ṡ0 T / 2 + s̈0 T² / 12.
pub(crate) fn brake(
    path: &JointPath,
    t0: f64,
    state: [f64; 3],
    limits: MotionLimits,
    max_duration: f64,
) -> Option<QuinticSegment> {
    let [p0, v0, a0] = state;
    let segment = |t: f64| QuinticSegment::new(t0, t, state, p0 + v0 * t / 2.0 + a0 * t * t / 12.0);
    // Braking from ṡ0 with s̈0 = 0 peaks at 1.5 ṡ0 / T in deceleration: start the search at half
    // the duration that needs, so that few steps reach the first feasible one.
    let first = path.at(p0).d_ds;
    let joint_speed = (first[0] * v0).abs().max((first[1] * v0).abs());
    let mut t = (0.75 * joint_speed / limits.acceleration).max(1e-3);
    let mut infeasible = None;
    loop {
        if t > max_duration {
            return None;
        }
        if segment(t).within(path, limits) {
            break;
        }
        infeasible = Some(t);
        t *= 1.2;
    }
    if let Some(mut lo) = infeasible {
        while t - lo > 1e-6 * t {
            let mid = 0.5 * (lo + t);
            if segment(mid).within(path, limits) {
                t = mid;
            } else {
                lo = mid;
            }
        }
    }
    Some(segment(t))
}

/// The maximum of a non-negative function on [0, 1].
fn peak(f: impl Fn(f64) -> f64) -> f64 {
    const N: usize = 128;
    let samples: Vec<f64> = (0..=N).map(|i| f(i as f64 / N as f64)).collect();
    let mut best = samples.iter().copied().fold(0.0, f64::max);
    for i in 0..=N {
        let left = if i == 0 { f64::MIN } else { samples[i - 1] };
        let right = if i == N { f64::MIN } else { samples[i + 1] };
        if samples[i] >= left && samples[i] >= right {
            let a = i.saturating_sub(1) as f64 / N as f64;
            let b = (i + 1).min(N) as f64 / N as f64;
            best = best.max(golden_max(&f, a, b));
        }
    }
    best
}

fn golden_max(f: &impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    const G: f64 = 0.618_033_988_749_894_8;
    let mut c = b - G * (b - a);
    let mut d = a + G * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    let mut best = fc.max(fd).max(f(a)).max(f(b));
    for _ in 0..80 {
        if fc >= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - G * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + G * (b - a);
            fd = f(d);
        }
        best = best.max(fc).max(fd);
        if b - a < 1e-14 {
            break;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    const SLR: JointPath = JointPath::StraightLegRaise { knee_flexion: 0.0 };

    #[test]
    fn minimum_jerk_peaks_are_the_textbook_ones() {
        let seg = QuinticSegment::new(0.0, 1.0, [0.0, 0.0, 0.0], 1.0);
        let (v, a) = seg.joint_peaks(&SLR);
        assert!((v - 1.875).abs() < 1e-12, "{v}");
        assert!((a - 10.0 / 3.0_f64.sqrt()).abs() < 1e-10, "{a}");
    }

    #[test]
    fn general_segment_meets_its_boundary_conditions() {
        let seg = QuinticSegment::new(2.0, 1.5, [0.3, -0.2, 0.05], 0.1);
        let eps = 1e-9;
        let s0 = seg.eval(2.0 + eps);
        assert!((s0[0] - 0.3).abs() < 1e-9 && (s0[1] + 0.2).abs() < 1e-7);
        assert!((s0[2] - 0.05).abs() < 1e-6);
        let s1 = seg.eval(3.5 - eps);
        assert!((s1[0] - 0.1).abs() < 1e-9 && s1[1].abs() < 1e-7 && s1[2].abs() < 1e-6);
    }

    #[test]
    fn timing_binds_on_speed_for_long_moves_and_on_acceleration_for_short_ones() {
        let limits = MotionLimits {
            speed: 1.0,
            acceleration: 5.0,
        };
        let long = rest_to_rest(&SLR, 0.0, 0.0, 1.5, limits).unwrap();
        let (v, a) = long.joint_peaks(&SLR);
        assert!((v - 1.0).abs() < 1e-12 && a < 5.0, "{v} {a}");
        let short = rest_to_rest(&SLR, 0.0, 0.0, 0.05, limits).unwrap();
        let (v, a) = short.joint_peaks(&SLR);
        assert!(v < 1.0 && (a - 5.0).abs() < 1e-11, "{v} {a}");
    }
}
