//! CPM-style therapy settings as a therapist enters them (degrees, °/min, seconds, newtons), and
//! their validation against the ranges the device and the paper allow.

use serde::{Deserialize, Serialize};

use super::RoutineError;
use super::path::Exercise;

/// Hip flexion the device may be asked for (paper: thigh flexion 90 ± 10°).
pub const HIP_ROM_LIMITS_DEG: (f64, f64) = (0.0, 100.0);
/// Knee flexion the device may be asked for (paper: knee flexion 130 ± 10°).
pub const KNEE_ROM_LIMITS_DEG: (f64, f64) = (0.0, 140.0);
/// Peak joint speed, °/min (the range of one commercial CPM device).
pub const SPEED_LIMITS_DEG_PER_MIN: (f64, f64) = (14.0, 230.0);
/// Peak joint acceleration, °/s².
pub const ACCELERATION_LIMITS_DEG_PER_S2: (f64, f64) = (0.1, 60.0);
/// Pause at each end, s (CPM devices offer 0–59 s).
pub const PAUSE_LIMITS_S: (f64, f64) = (0.0, 59.0);
/// Warm-up cycles (CPM practice is about 15).
pub const MAX_WARM_UP_CYCLES: u32 = 30;
/// Repetitions in one session.
pub const MAX_REPETITIONS: u32 = 1000;
/// Reverse-on-load threshold, N: 10–60 kg-force, the range of one commercial device.
pub const REVERSE_ON_LOAD_LIMITS_N: (f64, f64) = (10.0 * 9.80665, 60.0 * 9.80665);

/// One session's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TherapySettings {
    pub exercise: Exercise,
    /// Hip flexion [min, max], degrees. The leg raise moves over it; the heel slide must stay in it.
    pub hip_rom_deg: [f64; 2],
    /// Knee flexion [min, max], degrees. The heel slide moves over it; the leg raise holds the
    /// knee at its minimum (full extension for most patients).
    pub knee_rom_deg: [f64; 2],
    /// Peak joint speed (the faster of hip and knee), °/min.
    pub speed_deg_per_min: f64,
    /// Peak joint acceleration (hip and knee), °/s².
    pub max_acceleration_deg_per_s2: f64,
    /// Pause at the extension end, s.
    pub pause_at_extension_s: f64,
    /// Pause at the flexion end, s.
    pub pause_at_flexion_s: f64,
    /// Cycles whose range grows from mid-range to full before the repetitions.
    pub warm_up_cycles: u32,
    /// Full-range cycles after the warm-up.
    pub repetitions: u32,
    /// Load on the leg (heel force, N) above which the controller reverses toward extension.
    pub reverse_on_load_n: f64,
}

impl TherapySettings {
    /// A leg raise to `hip_max_deg` with moderate defaults.
    pub fn straight_leg_raise(hip_max_deg: f64) -> Self {
        Self {
            exercise: Exercise::StraightLegRaise,
            hip_rom_deg: [0.0, hip_max_deg],
            knee_rom_deg: [0.0, 90.0],
            ..Self::defaults()
        }
    }

    /// A heel slide to `knee_max_deg` with moderate defaults.
    pub fn heel_slide(knee_max_deg: f64) -> Self {
        Self {
            exercise: Exercise::HeelSlide,
            hip_rom_deg: [0.0, 100.0],
            knee_rom_deg: [0.0, knee_max_deg],
            ..Self::defaults()
        }
    }

    fn defaults() -> Self {
        Self {
            exercise: Exercise::HeelSlide,
            hip_rom_deg: [0.0, 100.0],
            knee_rom_deg: [0.0, 140.0],
            speed_deg_per_min: 90.0,
            max_acceleration_deg_per_s2: 10.0,
            pause_at_extension_s: 2.0,
            pause_at_flexion_s: 2.0,
            warm_up_cycles: 3,
            repetitions: 10,
            reverse_on_load_n: 150.0,
        }
    }

    /// Checks every field; the first problem found is returned.
    pub fn validate(&self) -> Result<(), RoutineError> {
        rom("hip", self.hip_rom_deg, HIP_ROM_LIMITS_DEG)?;
        rom("knee", self.knee_rom_deg, KNEE_ROM_LIMITS_DEG)?;
        in_range(
            "speed",
            self.speed_deg_per_min,
            SPEED_LIMITS_DEG_PER_MIN,
            "°/min",
        )?;
        in_range(
            "max acceleration",
            self.max_acceleration_deg_per_s2,
            ACCELERATION_LIMITS_DEG_PER_S2,
            "°/s²",
        )?;
        in_range(
            "pause at extension",
            self.pause_at_extension_s,
            PAUSE_LIMITS_S,
            "s",
        )?;
        in_range(
            "pause at flexion",
            self.pause_at_flexion_s,
            PAUSE_LIMITS_S,
            "s",
        )?;
        if self.warm_up_cycles > MAX_WARM_UP_CYCLES {
            return Err(RoutineError::SettingOutOfRange {
                field: "warm-up cycles",
                value: f64::from(self.warm_up_cycles),
                lo: 0.0,
                hi: f64::from(MAX_WARM_UP_CYCLES),
                unit: "cycles",
            });
        }
        if self.repetitions == 0 {
            return Err(RoutineError::NoRepetitions);
        }
        if self.repetitions > MAX_REPETITIONS {
            return Err(RoutineError::SettingOutOfRange {
                field: "repetitions",
                value: f64::from(self.repetitions),
                lo: 1.0,
                hi: f64::from(MAX_REPETITIONS),
                unit: "repetitions",
            });
        }
        in_range(
            "reverse-on-load threshold",
            self.reverse_on_load_n,
            REVERSE_ON_LOAD_LIMITS_N,
            "N",
        )
    }

    /// Peak joint speed, rad/s.
    pub fn speed_rad_per_s(&self) -> f64 {
        self.speed_deg_per_min.to_radians() / 60.0
    }

    /// Peak joint acceleration, rad/s².
    pub fn max_acceleration_rad_per_s2(&self) -> f64 {
        self.max_acceleration_deg_per_s2.to_radians()
    }
}

fn finite(field: &'static str, value: f64) -> Result<f64, RoutineError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(RoutineError::NonFinite { field, value })
    }
}

fn in_range(
    field: &'static str,
    value: f64,
    (lo, hi): (f64, f64),
    unit: &'static str,
) -> Result<(), RoutineError> {
    let value = finite(field, value)?;
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(RoutineError::SettingOutOfRange {
            field,
            value,
            lo,
            hi,
            unit,
        })
    }
}

fn rom(
    joint: &'static str,
    [min, max]: [f64; 2],
    (lo, hi): (f64, f64),
) -> Result<(), RoutineError> {
    let field = if joint == "hip" {
        "hip range of motion"
    } else {
        "knee range of motion"
    };
    let (min, max) = (finite(field, min)?, finite(field, max)?);
    if min < lo || max > hi {
        return Err(RoutineError::RomOutsideAllowed {
            joint,
            min,
            max,
            lo,
            hi,
        });
    }
    if max <= min {
        return Err(RoutineError::RomEmpty { joint, min, max });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        TherapySettings::straight_leg_raise(45.0)
            .validate()
            .unwrap();
        TherapySettings::heel_slide(120.0).validate().unwrap();
    }

    #[test]
    fn each_limit_is_enforced() {
        let ok = TherapySettings::heel_slide(120.0);
        let cases: Vec<(TherapySettings, &str)> = vec![
            (
                TherapySettings {
                    knee_rom_deg: [0.0, 141.0],
                    ..ok.clone()
                },
                "knee range",
            ),
            (
                TherapySettings {
                    hip_rom_deg: [-1.0, 40.0],
                    ..ok.clone()
                },
                "hip range",
            ),
            (
                TherapySettings {
                    knee_rom_deg: [30.0, 30.0],
                    ..ok.clone()
                },
                "empty",
            ),
            (
                TherapySettings {
                    speed_deg_per_min: 300.0,
                    ..ok.clone()
                },
                "speed",
            ),
            (
                TherapySettings {
                    speed_deg_per_min: f64::NAN,
                    ..ok.clone()
                },
                "finite",
            ),
            (
                TherapySettings {
                    pause_at_flexion_s: 60.0,
                    ..ok.clone()
                },
                "pause",
            ),
            (
                TherapySettings {
                    repetitions: 0,
                    ..ok.clone()
                },
                "repetition",
            ),
            (
                TherapySettings {
                    reverse_on_load_n: 20.0,
                    ..ok.clone()
                },
                "reverse",
            ),
        ];
        for (settings, word) in cases {
            let message = settings.validate().unwrap_err().to_string();
            assert!(
                message.contains(word),
                "{message:?} should mention {word:?}"
            );
        }
    }
}
