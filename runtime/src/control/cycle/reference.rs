//! The reference phase of a control cycle: where the joints should be now and a look-ahead
//! later (the routine's trajectory through the IK, or the protective stop's deceleration), with
//! the model's state at each reference configuration; the bumpless start that blends from where
//! the device rests into the routine; and the reference held when none can be computed.

use crate::control::estimator::Estimate;
use crate::control::{Controller, LEAD, Mode, NOW, START_BLEND_S, Target};
use crate::model::{DeviceModel, LegModel, ModelError, NA};
use crate::reference::device_reference_at;
use crate::safety::Violation;
use crate::safety::events::EventKind;
use crate::safety::stop::JointState;

impl<M: LegModel, D: DeviceModel> Controller<M, D> {
    /// Bumpless start: the plant rests a little off the routine's first pose (a held knee bends
    /// under the leg's weight), so the reference starts where the device is and blends into
    /// the routine's over `START_BLEND_S`.
    #[inline(always)]
    pub(in crate::control) fn bumpless_start(
        &mut self,
        t: f64,
        estimate: &Estimate,
        target: &mut Option<(Target, M::Kinematics)>,
    ) {
        if let Some((tg, _)) = target.as_mut() {
            if self.start_offset.is_none() && self.mode == Mode::Running {
                self.start_offset = Some((
                    [
                        estimate.q[0] - tg.joints.q[0],
                        estimate.q[1] - tg.joints.q[1],
                    ],
                    t,
                ));
            }
            if let (Some((offset, t0)), true) = (self.start_offset, tg.patient.is_some()) {
                let u = ((t - t0) / START_BLEND_S).clamp(0.0, 1.0);
                let s = 1.0 - u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
                let ds = -30.0 * u * u * (1.0 - u) * (1.0 - u) / START_BLEND_S;
                for i in 0..NA {
                    tg.joints.q[i] += offset[i] * s;
                    tg.joints.qd[i] += offset[i] * ds;
                }
            }
        }
    }

    /// The reference the feedforward's lead ahead of `t`, when there is one now.
    #[inline(always)]
    pub(in crate::control) fn lead_target(
        &mut self,
        t: f64,
        guess: &[f64; 6],
        now: bool,
    ) -> Option<(Target, M::Kinematics)> {
        if now {
            self.target_quiet(t + self.config.feedforward_lead_s, guess)
        } else {
            None
        }
    }

    /// The reference this cycle follows: this cycle's, else the last one held; without any,
    /// rest where the device is.
    #[inline(always)]
    pub(in crate::control) fn held_reference(
        &mut self,
        now: Option<&Target>,
        estimate: &Estimate,
    ) -> (Option<Target>, JointState) {
        let target = now.copied().or(self.last_target);
        let joints = target.map(|tg| tg.joints).unwrap_or(JointState {
            q: [estimate.q[0], estimate.q[1]],
            qd: [0.0; NA],
            qdd: [0.0; NA],
        });
        if let Some(tg) = target {
            self.last_target = Some(tg);
        }
        (target, joints)
    }

    /// The reference at `t` for the current mode, with the model's state at its configuration;
    /// a routine reference that cannot be computed latches a stop and returns the stop's
    /// reference instead.
    #[inline(always)]
    pub(in crate::control) fn target(
        &mut self,
        t: f64,
        guess: &[f64; 6],
        estimate: Option<&Estimate>,
    ) -> Option<(Target, M::Kinematics)> {
        if matches!(self.mode, Mode::Running | Mode::Finished | Mode::Idle) {
            match self.routine_target(t, NOW) {
                Ok(target) => return Some(target),
                Err(e) => self.protective_stop(
                    t,
                    Violation::new(
                        EventKind::ModelError,
                        "reference",
                        format!("reference at t = {t:.3} s: {e}"),
                    ),
                    estimate,
                ),
            }
        }
        self.stop_target(t, guess)
    }

    /// The reference at `t` without side effects (for the feedforward's look-ahead).
    #[inline(always)]
    fn target_quiet(&mut self, t: f64, guess: &[f64; 6]) -> Option<(Target, M::Kinematics)> {
        if matches!(self.mode, Mode::Running | Mode::Finished) {
            return self.routine_target(t, LEAD).ok();
        }
        self.stop_target(t, guess)
    }

    /// The routine's reference at `t` (`which`: [`NOW`] or [`LEAD`], whose sampling hint to use).
    #[inline(always)]
    fn routine_target(
        &mut self,
        t: f64,
        which: usize,
    ) -> Result<(Target, M::Kinematics), ModelError> {
        let s = self
            .trajectory
            .sample_with_hint(t, &mut self.sample_hints[which])
            .map_err(|e| ModelError::Backend(e.to_string()))?;
        let (r, kin) = device_reference_at(&self.model, &s)?;
        let target = Target {
            joints: JointState {
                q: [r.q[0], r.q[1]],
                qd: r.qd_a,
                qdd: r.qdd_a,
            },
            q: r.q,
            patient: Some(r.patient),
            phase: Some(s.phase),
        };
        Ok((target, kin))
    }

    /// The protective stop's reference at `t`, if one is under way.
    fn stop_target(&self, t: f64, guess: &[f64; 6]) -> Option<(Target, M::Kinematics)> {
        let stop = self.stop.as_ref()?;
        let joints = stop.at(t);
        let q = self.model.passive_coordinates(&joints.q, guess).ok()?;
        let kin = self.model.kinematics(&q).ok()?;
        let target = Target {
            joints,
            q,
            patient: None,
            phase: None,
        };
        Some((target, kin))
    }
}
