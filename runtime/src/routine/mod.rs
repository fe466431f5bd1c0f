//! Therapy routines in the patient's joint space: CPM-style settings, the two exercises
//! (straight-leg raise, heel slide), and the smooth time trajectories the controller follows,
//! including the reversal it asks for when the load on the leg exceeds the threshold.
//!
//! Joint space is (φ_h, κ): hip flexion φ_h = π − ρ1 and knee flexion κ = ρ2. Settings are in
//! degrees (what clinicians write); everything sampled is in radians. Each exercise moves one
//! *path coordinate* (φ_h for the leg raise, κ for the heel slide) and the other joint follows
//! from it (see [`path`]); the timing rules (peak joint speed equal to the set speed, a maximum
//! joint acceleration) are applied to both joints.

pub mod path;
pub(crate) mod segment;
pub mod settings;
pub mod trajectory;

pub use path::{Exercise, JointMotion, JointPath, PathPoint, heel_slide_hip_flexion};
pub use settings::TherapySettings;
pub use trajectory::{Motion, Phase, PhaseSpan, Trajectory, TrajectorySample};

use thiserror::Error;

/// Why a routine could not be planned or sampled.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RoutineError {
    #[error("{field} must be a finite number, got {value}")]
    NonFinite { field: &'static str, value: f64 },
    #[error("{joint} range of motion {min}°–{max}° is outside the allowed {lo}°–{hi}°")]
    RomOutsideAllowed {
        joint: &'static str,
        min: f64,
        max: f64,
        lo: f64,
        hi: f64,
    },
    #[error("{joint} range of motion {min}°–{max}° is empty: the maximum must exceed the minimum")]
    RomEmpty {
        joint: &'static str,
        min: f64,
        max: f64,
    },
    #[error("{field} {value} is outside the allowed {lo}–{hi} {unit}")]
    SettingOutOfRange {
        field: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
        unit: &'static str,
    },
    #[error("at least one repetition is needed")]
    NoRepetitions,
    #[error(
        "heel slide over knee {knee_min}°–{knee_max}° needs hip flexion {hip_min:.1}°–{hip_max:.1}°, \
         outside the patient's hip range {hip_rom_min}°–{hip_rom_max}°"
    )]
    HeelSlideOutsideHipRom {
        knee_min: f64,
        knee_max: f64,
        hip_min: f64,
        hip_max: f64,
        hip_rom_min: f64,
        hip_rom_max: f64,
    },
    #[error("leg {segment} length must be finite and positive, got {value}")]
    InvalidLeg { segment: &'static str, value: f64 },
}
