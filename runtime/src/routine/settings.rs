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
/// Knee flexion below which no routine may go, degrees: the leg loop is singular with the knee
/// straight (det ∂Φ_leg/∂(ρ1, ρ2) = T S sin ρ2), so the knee is never driven to full extension.
pub const MIN_KNEE_FLEXION_DEG: f64 = 2.0;
/// The straight-leg raise holds the knee here by default: "knee extended within 5°".
pub const DEFAULT_SLR_KNEE_FLEXION_DEG: f64 = 5.0;
/// The knee flexion a straight-leg raise may hold, degrees.
pub const SLR_KNEE_FLEXION_LIMITS_DEG: (f64, f64) = (MIN_KNEE_FLEXION_DEG, 30.0);
/// The heel slide's default extension end, degrees. With the knee free (a relaxed patient) and
/// the heel pinned to the foot plate, the leg is a three-hinge arch: the gravity moment at the
/// knee is carried by a thrust along the leg that grows as 1/sin κ (≈ 530 N at 5°, ≈ 140 N at
/// 20° for the default patient), so the slide starts at 20°.
pub const DEFAULT_HEEL_SLIDE_KNEE_MIN_DEG: f64 = 20.0;
/// Reverse-on-load threshold, N: 10–60 kg-force, the range of one commercial device.
pub const REVERSE_ON_LOAD_LIMITS_N: (f64, f64) = (10.0 * 9.80665, 60.0 * 9.80665);

/// One session's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TherapySettings {
    pub exercise: Exercise,
    /// Hip flexion [min, max], degrees. The leg raise moves over it; the heel slide must stay in it.
    pub hip_rom_deg: [f64; 2],
    /// Knee flexion [min, max], degrees. The heel slide moves over it (its minimum at least
    /// [`MIN_KNEE_FLEXION_DEG`]); the leg raise holds the knee at `slr_knee_flexion_deg`, which
    /// must lie in it.
    pub knee_rom_deg: [f64; 2],
    /// The knee flexion the straight-leg raise holds, degrees: "knee extended within 5°" by
    /// default. Never 0: the leg loop is singular with the knee straight.
    #[serde(default = "default_slr_knee_flexion")]
    pub slr_knee_flexion_deg: f64,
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

    /// A heel slide from [`DEFAULT_HEEL_SLIDE_KNEE_MIN_DEG`] to `knee_max_deg` with moderate
    /// defaults.
    pub fn heel_slide(knee_max_deg: f64) -> Self {
        Self {
            exercise: Exercise::HeelSlide,
            hip_rom_deg: [0.0, 100.0],
            knee_rom_deg: [DEFAULT_HEEL_SLIDE_KNEE_MIN_DEG, knee_max_deg],
            ..Self::defaults()
        }
    }

    fn defaults() -> Self {
        Self {
            exercise: Exercise::HeelSlide,
            hip_rom_deg: [0.0, 100.0],
            knee_rom_deg: [0.0, 140.0],
            slr_knee_flexion_deg: DEFAULT_SLR_KNEE_FLEXION_DEG,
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
        match self.exercise {
            Exercise::StraightLegRaise => {
                in_range(
                    "straight-leg raise knee flexion",
                    self.slr_knee_flexion_deg,
                    SLR_KNEE_FLEXION_LIMITS_DEG,
                    "°",
                )?;
                let [lo, hi] = self.knee_rom_deg;
                if !(lo..=hi).contains(&self.slr_knee_flexion_deg) {
                    return Err(RoutineError::SettingOutOfRange {
                        field: "straight-leg raise knee flexion (must lie in the knee range)",
                        value: self.slr_knee_flexion_deg,
                        lo,
                        hi,
                        unit: "°",
                    });
                }
            }
            Exercise::HeelSlide => {
                if self.knee_rom_deg[0] < MIN_KNEE_FLEXION_DEG {
                    return Err(RoutineError::SettingOutOfRange {
                        field: "heel slide knee range minimum (the leg loop is singular with the \
                                knee straight)",
                        value: self.knee_rom_deg[0],
                        lo: MIN_KNEE_FLEXION_DEG,
                        hi: self.knee_rom_deg[1],
                        unit: "°",
                    });
                }
            }
        }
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

fn default_slr_knee_flexion() -> f64 {
    DEFAULT_SLR_KNEE_FLEXION_DEG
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
            (
                TherapySettings {
                    knee_rom_deg: [0.0, 120.0],
                    ..ok.clone()
                },
                "singular",
            ),
            (
                TherapySettings {
                    slr_knee_flexion_deg: 0.0,
                    ..TherapySettings::straight_leg_raise(45.0)
                },
                "straight-leg raise knee",
            ),
            (
                TherapySettings {
                    knee_rom_deg: [10.0, 90.0],
                    ..TherapySettings::straight_leg_raise(45.0)
                },
                "must lie in the knee range",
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
