//! The feedback phase of a control cycle: PD on the actuated joints, mode by mode on the
//! reduced inertia at the reference (clamped), with extra damping for each link–spring
//! resonance, both low-passed; the link torque demanded is the feedforward plus that feedback.

use crate::control::estimator::Estimate;
use crate::control::feedforward::Feedforward;
use crate::control::{Controller, Target, modal_gains};
use crate::model::{DeviceModel, LegModel, NA};
use crate::safety::stop::JointState;

impl<M: LegModel, D: DeviceModel> Controller<M, D> {
    /// The link torque demanded this cycle, N·m.
    #[inline(always)]
    pub(in crate::control) fn feedback_demand(
        &mut self,
        target: Option<Target>,
        kin: Option<&M::Kinematics>,
        joints: &JointState,
        estimate: &Estimate,
        feed: &Feedforward,
    ) -> [f64; NA] {
        let lightest = [
            [self.config.mass_bounds[0], 0.0],
            [0.0, self.config.mass_bounds[0]],
        ];
        // Only M_r is used: at the reference's state it is read alone (the reduced dynamics
        // would also refuse a non-finite q̇, so that is checked here).
        let mass = target
            .and_then(|tg| match kin {
                Some(kin) if tg.joints.qd.iter().all(|v| v.is_finite()) => {
                    self.model.reduced_mass_matrix_at(kin).ok()
                }
                Some(_) => None,
                None => self
                    .model
                    .reduced_dynamics(&tg.q, &tg.joints.qd)
                    .ok()
                    .map(|r| r.mass),
            })
            .unwrap_or(lightest);
        let gains = modal_gains(
            &mass,
            self.config.mass_bounds,
            (self.config.outer_bandwidth, self.config.outer_damping),
            (self.factors.softest_spring, self.config.spring_mode_damping),
        );
        let e = [joints.q[0] - estimate.q[0], joints.q[1] - estimate.q[1]];
        let ed = [
            joints.qd[0] - estimate.qd_a[0],
            joints.qd[1] - estimate.qd_a[1],
        ];
        let (slow, fast) = (self.factors.feedback, self.factors.resonance);
        for i in 0..NA {
            let (k, d, r) = (
                gains.stiffness[i],
                gains.damping[i],
                gains.resonance_damping[i],
            );
            let outer = k[0] * e[0] + k[1] * e[1] + d[0] * ed[0] + d[1] * ed[1];
            let resonance = r[0] * ed[0] + r[1] * ed[1];
            if outer.is_finite() && resonance.is_finite() {
                self.feedback[i] += slow * (outer - self.feedback[i]);
                self.resonance_feedback[i] += fast * (resonance - self.resonance_feedback[i]);
            }
        }
        let tau_demand: [f64; NA] =
            std::array::from_fn(|i| feed.tau[i] + self.feedback[i] + self.resonance_feedback[i]);
        tau_demand
    }
}
