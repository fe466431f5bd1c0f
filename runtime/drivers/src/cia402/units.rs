//! Unit conversions between drive units and SI at the gearbox output (see `hal` for the sides):
//! - position: encoder increments of the motor shaft ↔ rad at the output,
//!   θ = s (inc − inc₀) · 2π / (increments per motor turn · N);
//! - velocity: motor rpm ↔ rad/s at the output, θ̇ = s · rpm · 2π / 60 / N;
//! - torque: per mille of the motor rated torque (0x6076, mN·m) ↔ N·m at the output,
//!   τ = s · ‰ / 1000 · rated / 1000 · N;
//!
//! with s = ±1 the mounting polarity and N the gear ratio (motor turns per output turn).

use core::f64::consts::TAU;

/// Direction of the joint relative to the motor's positive direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Polarity {
    #[default]
    Normal,
    Reversed,
}

impl Polarity {
    pub fn sign(self) -> f64 {
        match self {
            Polarity::Normal => 1.0,
            Polarity::Reversed => -1.0,
        }
    }
}

/// A value that has no representation in drive units.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnitError {
    #[error("{quantity} must be finite, got {value}")]
    NotFinite { quantity: &'static str, value: f64 },
    #[error("{quantity} {value} {unit} does not fit the drive's {range} range")]
    OutOfRange {
        quantity: &'static str,
        value: f64,
        unit: &'static str,
        range: &'static str,
    },
    #[error("{quantity} must be positive, got {value}")]
    NotPositive { quantity: &'static str, value: f64 },
}

/// rpm → rad/s (same shaft).
pub fn rpm_to_rad_per_s(rpm: f64) -> f64 {
    rpm * TAU / 60.0
}

/// rad/s → rpm (same shaft).
pub fn rad_per_s_to_rpm(rad_per_s: f64) -> f64 {
    rad_per_s * 60.0 / TAU
}

/// Per mille of the rated torque → N·m (same shaft).
pub fn permille_to_nm(permille: f64, rated_torque_mnm: u32) -> f64 {
    permille / 1000.0 * f64::from(rated_torque_mnm) / 1000.0
}

/// N·m → per mille of the rated torque (same shaft).
pub fn nm_to_permille(nm: f64, rated_torque_mnm: u32) -> f64 {
    nm * 1000.0 / (f64::from(rated_torque_mnm) / 1000.0)
}

/// The conversions of one drive, with its encoder, gearbox, mounting and motor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveUnits {
    increments_per_motor_turn: u32,
    gear_ratio: f64,
    polarity: Polarity,
    zero_offset_increments: i32,
    rated_torque_mnm: u32,
}

fn checked_round(
    value: f64,
    quantity: &'static str,
    unit: &'static str,
    min: f64,
    max: f64,
    range: &'static str,
) -> Result<f64, UnitError> {
    if !value.is_finite() {
        return Err(UnitError::NotFinite { quantity, value });
    }
    let rounded = libm::round(value);
    if rounded < min || rounded > max {
        return Err(UnitError::OutOfRange {
            quantity,
            value,
            unit,
            range,
        });
    }
    Ok(rounded)
}

impl DriveUnits {
    /// `zero_offset_increments` is the encoder reading at θ = 0.
    pub fn new(
        increments_per_motor_turn: u32,
        gear_ratio: f64,
        polarity: Polarity,
        zero_offset_increments: i32,
        rated_torque_mnm: u32,
    ) -> Result<Self, UnitError> {
        if increments_per_motor_turn == 0 {
            return Err(UnitError::NotPositive {
                quantity: "encoder increments per motor turn",
                value: 0.0,
            });
        }
        if !gear_ratio.is_finite() {
            return Err(UnitError::NotFinite {
                quantity: "gear ratio",
                value: gear_ratio,
            });
        }
        if gear_ratio <= 0.0 {
            return Err(UnitError::NotPositive {
                quantity: "gear ratio",
                value: gear_ratio,
            });
        }
        if rated_torque_mnm == 0 {
            return Err(UnitError::NotPositive {
                quantity: "motor rated torque (0x6076)",
                value: 0.0,
            });
        }
        Ok(DriveUnits {
            increments_per_motor_turn,
            gear_ratio,
            polarity,
            zero_offset_increments,
            rated_torque_mnm,
        })
    }

    pub fn gear_ratio(&self) -> f64 {
        self.gear_ratio
    }
    pub fn rated_torque_mnm(&self) -> u32 {
        self.rated_torque_mnm
    }
    pub fn increments_per_motor_turn(&self) -> u32 {
        self.increments_per_motor_turn
    }
    pub fn polarity(&self) -> Polarity {
        self.polarity
    }

    fn rad_per_increment(&self) -> f64 {
        TAU / (f64::from(self.increments_per_motor_turn) * self.gear_ratio)
    }

    /// Encoder increments → θ (rad at the output).
    pub fn position_from_increments(&self, increments: i32) -> f64 {
        let relative = i64::from(increments) - i64::from(self.zero_offset_increments);
        self.polarity.sign() * relative as f64 * self.rad_per_increment()
    }

    /// θ (rad at the output) → encoder increments.
    pub fn increments_from_position(&self, position: f64) -> Result<i32, UnitError> {
        let relative = self.polarity.sign() * position / self.rad_per_increment();
        let absolute = relative + f64::from(self.zero_offset_increments);
        let value = checked_round(
            absolute,
            "position",
            "increments",
            f64::from(i32::MIN),
            f64::from(i32::MAX),
            "INTEGER32",
        )?;
        Ok(value as i32)
    }

    /// Motor rpm → θ̇ (rad/s at the output).
    pub fn velocity_from_rpm(&self, rpm: i32) -> f64 {
        self.polarity.sign() * rpm_to_rad_per_s(f64::from(rpm)) / self.gear_ratio
    }

    /// θ̇ (rad/s at the output) → motor rpm.
    pub fn rpm_from_velocity(&self, velocity: f64) -> Result<i32, UnitError> {
        let rpm = self.polarity.sign() * rad_per_s_to_rpm(velocity) * self.gear_ratio;
        let value = checked_round(
            rpm,
            "velocity",
            "rpm",
            f64::from(i32::MIN),
            f64::from(i32::MAX),
            "INTEGER32",
        )?;
        Ok(value as i32)
    }

    /// Per mille of rated motor torque → τ (N·m at the output).
    pub fn torque_from_permille(&self, permille: i16) -> f64 {
        self.polarity.sign()
            * permille_to_nm(f64::from(permille), self.rated_torque_mnm)
            * self.gear_ratio
    }

    /// τ (N·m at the output) → per mille of rated motor torque.
    pub fn permille_from_torque(&self, torque: f64) -> Result<i16, UnitError> {
        let permille =
            self.polarity.sign() * nm_to_permille(torque / self.gear_ratio, self.rated_torque_mnm);
        let value = checked_round(
            permille,
            "torque",
            "per mille",
            f64::from(i16::MIN),
            f64::from(i16::MAX),
            "INTEGER16",
        )?;
        Ok(value as i16)
    }

    /// A torque limit (N·m at the output, magnitude) → 0x6072 (‰, UNSIGNED16). Rounded down so
    /// the drive never allows more than asked.
    pub fn max_torque_permille(&self, limit: f64) -> Result<u16, UnitError> {
        if !limit.is_finite() {
            return Err(UnitError::NotFinite {
                quantity: "torque limit",
                value: limit,
            });
        }
        if limit <= 0.0 {
            return Err(UnitError::NotPositive {
                quantity: "torque limit",
                value: limit,
            });
        }
        let permille = libm::floor(nm_to_permille(
            limit / self.gear_ratio,
            self.rated_torque_mnm,
        ));
        if permille < 1.0 || permille > f64::from(u16::MAX) {
            return Err(UnitError::OutOfRange {
                quantity: "torque limit",
                value: limit,
                unit: "N·m",
                range: "0x6072 1..=65535 per mille",
            });
        }
        Ok(permille as u16)
    }

    /// A speed limit (rad/s at the output, magnitude) → 0x6080 (motor rpm, UNSIGNED32), rounded
    /// down.
    pub fn max_motor_speed_rpm(&self, limit: f64) -> Result<u32, UnitError> {
        if !limit.is_finite() {
            return Err(UnitError::NotFinite {
                quantity: "speed limit",
                value: limit,
            });
        }
        if limit <= 0.0 {
            return Err(UnitError::NotPositive {
                quantity: "speed limit",
                value: limit,
            });
        }
        let rpm = libm::floor(rad_per_s_to_rpm(limit) * self.gear_ratio);
        if rpm < 1.0 || rpm > f64::from(u32::MAX) {
            return Err(UnitError::OutOfRange {
                quantity: "speed limit",
                value: limit,
                unit: "rad/s",
                range: "0x6080 1..=4294967295 rpm",
            });
        }
        Ok(rpm as u32)
    }

    /// Output position limits (rad, `min < max`) → 0x607D (min, max) in increments, ordered
    /// for the drive whatever the polarity, and rounded inwards so the drive's range never
    /// exceeds the one asked for.
    pub fn position_limits_increments(&self, min: f64, max: f64) -> Result<(i32, i32), UnitError> {
        for (quantity, value) in [("minimum position", min), ("maximum position", max)] {
            if !value.is_finite() {
                return Err(UnitError::NotFinite { quantity, value });
            }
        }
        if min >= max {
            return Err(UnitError::OutOfRange {
                quantity: "position range width",
                value: max - min,
                unit: "rad",
                range: "positive (minimum below maximum)",
            });
        }
        let mut at_min = self.increments_from_position(min)?;
        let mut at_max = self.increments_from_position(max)?;
        // One increment towards the inside of the range, in increment space.
        let inward: i32 = match self.polarity {
            Polarity::Normal => 1,
            Polarity::Reversed => -1,
        };
        if self.position_from_increments(at_min) < min {
            at_min = at_min.saturating_add(inward);
        }
        if self.position_from_increments(at_max) > max {
            at_max = at_max.saturating_sub(inward);
        }
        Ok((at_min.min(at_max), at_min.max(at_max)))
    }
}
