//! A [`LinkAngleSensor`] from two quaternion sources (two IMUs, or an IMU and a fixed
//! reference) and a [`LinkAngleEstimator`]. It also watches for frozen data: the BNO055 fuses
//! at 100 Hz and its output carries noise, so a quaternion that stays bit-identical for longer
//! than `freeze_timeout` means the fusion (or the chip) has stopped.

use super::bno055::{ImuError, QuaternionSource};
use super::link_angle::{LinkAngleError, LinkAngleEstimator};
use super::quaternion::Quaternion;
use crate::clock::Clock;
use crate::hal::{LinkAngleSample, LinkAngleSensor, SampleStamp};
use core::time::Duration;

/// Why a link angle could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkSensorError {
    #[error("{which} IMU: {source}")]
    Imu {
        which: &'static str,
        #[source]
        source: ImuError,
    },
    #[error(transparent)]
    Angle(#[from] LinkAngleError),
    #[error("{which} IMU data frozen: unchanged for {unchanged_for:?} (limit {limit:?})")]
    Frozen {
        which: &'static str,
        unchanged_for: Duration,
        limit: Duration,
    },
}

#[derive(Debug, Clone, Copy)]
struct Freshness {
    last: Option<Quaternion>,
    changed_at: Duration,
}

impl Freshness {
    fn new(now: Duration) -> Self {
        Freshness {
            last: None,
            changed_at: now,
        }
    }
    /// Records a reading; true if it differs from the previous one.
    fn update(&mut self, q: Quaternion, now: Duration) -> bool {
        let changed = self.last != Some(q);
        if changed {
            self.last = Some(q);
            self.changed_at = now;
        }
        changed
    }
}

/// The angle of a link from IMU quaternions.
pub struct ImuLinkSensor<R, L, C> {
    reference: R,
    link: L,
    clock: C,
    estimator: LinkAngleEstimator,
    freeze_timeout: Duration,
    fresh_ref: Freshness,
    fresh_link: Freshness,
    counter: u64,
    sample_time: Duration,
}

impl<R: QuaternionSource, L: QuaternionSource, C: Clock> ImuLinkSensor<R, L, C> {
    /// `freeze_timeout`: how long unchanged data are accepted (10 fusion periods = 100 ms is a
    /// sensible value for the BNO055).
    pub fn new(
        reference: R,
        link: L,
        clock: C,
        estimator: LinkAngleEstimator,
        freeze_timeout: Duration,
    ) -> Self {
        let now = clock.now();
        ImuLinkSensor {
            reference,
            link,
            clock,
            estimator,
            freeze_timeout,
            fresh_ref: Freshness::new(now),
            fresh_link: Freshness::new(now),
            counter: 0,
            sample_time: now,
        }
    }

    fn read_both(&mut self) -> Result<(Quaternion, Quaternion), LinkSensorError> {
        let q_ref = self
            .reference
            .read_quaternion()
            .map_err(|source| LinkSensorError::Imu {
                which: "reference",
                source,
            })?;
        let q_link = self
            .link
            .read_quaternion()
            .map_err(|source| LinkSensorError::Imu {
                which: "link",
                source,
            })?;
        Ok((q_ref, q_link))
    }

    /// Declares the present pose to be at `known_angle` (rad).
    pub fn calibrate(&mut self, known_angle: f64) -> Result<(), LinkSensorError> {
        let (q_ref, q_link) = self.read_both()?;
        self.estimator.calibrate(q_ref, q_link, known_angle)?;
        Ok(())
    }

    pub fn estimator(&self) -> &LinkAngleEstimator {
        &self.estimator
    }

    /// The newest angle; see [`LinkAngleSensor::read_angle`].
    pub fn read(&mut self) -> Result<LinkAngleSample, LinkSensorError> {
        let (q_ref, q_link) = self.read_both()?;
        let now = self.clock.now();
        let mut changed = self.fresh_link.update(q_link, now);
        if !self.reference.is_constant() {
            changed |= self.fresh_ref.update(q_ref, now);
        }
        let sources = [
            ("link", self.fresh_link.changed_at, true),
            (
                "reference",
                self.fresh_ref.changed_at,
                !self.reference.is_constant(),
            ),
        ];
        for (which, changed_at, watched) in sources {
            let unchanged_for = now.saturating_sub(changed_at);
            if watched && unchanged_for > self.freeze_timeout {
                return Err(LinkSensorError::Frozen {
                    which,
                    unchanged_for,
                    limit: self.freeze_timeout,
                });
            }
        }
        if changed {
            self.counter += 1;
            self.sample_time = now;
        }
        let angle = self.estimator.angle(q_ref, q_link)?;
        Ok(LinkAngleSample {
            angle,
            stamp: SampleStamp {
                counter: self.counter,
                time: self.sample_time,
            },
        })
    }
}

impl<R: QuaternionSource, L: QuaternionSource, C: Clock> LinkAngleSensor
    for ImuLinkSensor<R, L, C>
{
    type Error = LinkSensorError;
    fn read_angle(&mut self) -> Result<LinkAngleSample, LinkSensorError> {
        self.read()
    }
}
