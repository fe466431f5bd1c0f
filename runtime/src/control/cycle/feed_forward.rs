//! The feed-forward phase of a control cycle: the computed torque of device + leg at the
//! reference, taken the inner loop's delay ahead (t + t_lead) so the spring torque arrives on
//! time, its rate for the inner loop's setpoint, and optionally its gravity part moved to the
//! estimated state. The feedforward at t itself is returned too: the heel force the reference
//! motion should produce, which reverse-on-load compares with the estimate.

use crate::control::estimator::Estimate;
use crate::control::feedforward::{Feedforward, feedforward, feedforward_at};
use crate::control::{Controller, Target};
use crate::model::{DeviceModel, LegModel, NA};

/// The feed-forward of one cycle.
pub(in crate::control) struct FeedForward {
    /// The feedforward applied (the look-ahead's, else now's, else the last one).
    pub feed: Feedforward,
    /// dτ_ff/dt along the reference, N·m/s.
    pub rate: [f64; NA],
    /// The feedforward at t, if it could be computed.
    pub now: Option<Feedforward>,
}

impl<M: LegModel, D: DeviceModel> Controller<M, D> {
    #[inline(always)]
    pub(in crate::control) fn feed_forward(
        &mut self,
        reference_now: Option<&(Target, M::Kinematics)>,
        reference_ahead: Option<&(Target, M::Kinematics)>,
        estimate: &Estimate,
        estimate_kin: Option<&M::Kinematics>,
    ) -> FeedForward {
        // Each instant's model calls read the state its reference came with.
        let ff_now = reference_now.and_then(|(tg, kin)| {
            feedforward_at(&self.model, self.knee, kin, &tg.joints.qd, &tg.joints.qdd).ok()
        });
        let ff_lead = reference_ahead.and_then(|(tg, kin)| {
            feedforward_at(&self.model, self.knee, kin, &tg.joints.qd, &tg.joints.qdd).ok()
        });
        // The reference's own torque rate, for the inner loop's setpoint rate.
        let lead = self.config.feedforward_lead_s;
        let feed_rate: [f64; NA] = match (ff_lead, ff_now, lead > 0.0) {
            (Some(ahead), Some(now), true) => {
                std::array::from_fn(|i| (ahead.tau[i] - now.tau[i]) / lead)
            }
            _ => [0.0; NA],
        };
        let ff = ff_lead.or(ff_now);
        // Gravity (and the knee's static share) at the estimated state instead of the
        // reference's: the leg near extension has a negative gravity stiffness along its axis
        // (the arch thrust grows as the knee straightens), which position feedback alone would
        // have to overcome; compensating it where the leg is removes it.
        let ff = ff.map(|mut f| {
            let zero = [0.0; NA];
            let reference = reference_ahead.or(reference_now).map(|(_, kin)| kin);
            if let (true, true, Some(kin_ref)) =
                (self.config.gravity_at_estimate, estimate.closed, reference)
            {
                let here = match estimate_kin {
                    Some(kin) => feedforward_at(&self.model, self.knee, kin, &zero, &zero),
                    None => feedforward(&self.model, self.knee, &estimate.q, &zero, &zero),
                };
                let there = feedforward_at(&self.model, self.knee, kin_ref, &zero, &zero);
                if let (Ok(here), Ok(there)) = (here, there) {
                    for i in 0..NA {
                        f.tau[i] += here.tau[i] - there.tau[i];
                    }
                }
            }
            f
        });
        let feed = match ff {
            Some(f) => {
                self.last_feedforward = f;
                f
            }
            None => self.last_feedforward,
        };
        FeedForward {
            feed,
            rate: feed_rate,
            now: ff_now,
        }
    }
}
