//! The patient's leg as the controller needs it: segment lengths, masses, centres of mass and
//! inertias of the thigh and of the shank (knee → heel, the foot lumped in), estimated from height
//! and body mass with a standard anthropometric table, with measured lengths taking precedence.
//!
//! Tables:
//! - [`AnthropometricTable::WinterDempster`] (default): Drillis & Contini segment lengths and
//!   Dempster's mass fractions as tabulated by Winter (Biomechanics and Motor Control of Human
//!   Movement, Fig. 4.1 and Table 4.1). The shank uses Winter's "leg + foot" row, whose COM and
//!   radius of gyration are fractions of the knee–ankle length.
//! - [`AnthropometricTable::DeLeva1996`]: de Leva, J. Biomech. 29:1223 (1996), Table 4, sex-specific
//!   (thigh HJC–KJC, shank KJC–LMAL, foot HEEL–TTIP). Lengths are the table's mean segment
//!   lengths divided by its mean stature (1741 mm male, 1735 mm female). The radius of gyration
//!   used for rotation in the sagittal plane is the table's "transverse" column (the axis
//!   normal to the sagittal plane; the "sagittal" column differs by at most 2 % for these
//!   segments). de Leva gives no ankle height, so the Drillis & Contini 0.039 H is used, and the
//!   foot is lumped into the shank as a body whose COM lies on the knee–heel line halfway between
//!   the ankle and the heel (its anterior offset is outside a model whose COM is a distance along
//!   the segment).
//!
//! The paper's regressions (Eqs. 1–2) are not implemented: Eq. 2 lacks the coefficient of its
//! volume term and is not dimensionally consistent (errata 7), and both need perimeters the
//! device does not measure.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Heights the device is designed for (paper, Sec. 3); outside, building a [`Patient`] needs
/// [`PatientSpec::force_height`].
pub const DESIGN_HEIGHT_RANGE_M: (f64, f64) = (1.40, 1.90);
/// Heights refused even when forced: no adult the tables describe is outside.
pub const PLAUSIBLE_HEIGHT_RANGE_M: (f64, f64) = (0.50, 2.50);
/// Body masses accepted as input at all (a guard against typos). The masses a routine can
/// serve follow from the device's capacity at the patient's height ([`crate::capacity`]).
pub const PLAUSIBLE_BODY_MASS_RANGE_KG: (f64, f64) = (20.0, 250.0);
/// The normal body-mass index range the paper designs for (BMI = M / H²).
pub const NORMAL_BMI_RANGE: (f64, f64) = (20.0, 25.0);
/// A measured length differing from the table's estimate by more than this fraction is reported.
pub const MEASURED_LENGTH_TOLERANCE: f64 = 0.15;

/// Drillis & Contini: ankle height (floor/heel to ankle joint) as a fraction of height.
const ANKLE_HEIGHT_FRACTION: f64 = 0.039;

/// The patient's sex, used by sex-specific tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sex {
    Female,
    Male,
}

/// Which anthropometric table estimates the segments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnthropometricTable {
    /// Drillis & Contini lengths with Winter/Dempster mass fractions (sex-neutral).
    #[default]
    WinterDempster,
    /// de Leva 1996, sex-specific; needs [`PatientSpec::sex`].
    DeLeva1996,
}

/// Which leg segment a length or a diagnostic refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentName {
    /// Hip joint centre to knee joint centre.
    Thigh,
    /// Knee joint centre to ankle joint centre (the anatomical leg).
    Leg,
    /// Ankle joint centre to the heel/sole.
    AnkleHeight,
}

impl std::fmt::Display for SegmentName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SegmentName::Thigh => "thigh (hip–knee)",
            SegmentName::Leg => "leg (knee–ankle)",
            SegmentName::AnkleHeight => "ankle height",
        })
    }
}

/// Lengths measured on the patient (m); each one given replaces the table's estimate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct MeasuredLengths {
    pub thigh_m: Option<f64>,
    /// Knee–ankle; the model's shank adds the ankle height to reach the heel.
    pub leg_m: Option<f64>,
    pub ankle_height_m: Option<f64>,
}

/// What is known about a patient before estimation: build one with [`PatientSpec::new`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PatientSpec {
    pub height_m: f64,
    pub body_mass_kg: f64,
    pub sex: Option<Sex>,
    pub table: AnthropometricTable,
    pub measured: MeasuredLengths,
    /// Accept a height outside [`DESIGN_HEIGHT_RANGE_M`] (a warning is recorded instead).
    pub force_height: bool,
}

/// One rigid segment of the leg model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Joint to joint (thigh: hip–knee; shank: knee–heel), m.
    pub length: f64,
    /// kg.
    pub mass: f64,
    /// Distance of the centre of mass from the proximal joint along the segment, m.
    pub com: f64,
    /// Moment of inertia about the centre of mass for rotation in the sagittal plane, kg·m².
    pub inertia: f64,
}

/// The two lengths that place the heel relative to the hip.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LegGeometry {
    /// Hip–knee, m.
    pub thigh: f64,
    /// Knee–heel, m.
    pub shank: f64,
}

impl LegGeometry {
    /// Checks that both lengths are finite and positive.
    pub fn new(thigh: f64, shank: f64) -> Result<Self, PatientError> {
        for (segment, value) in [("thigh", thigh), ("shank", shank)] {
            if !value.is_finite() || value <= 0.0 {
                return Err(PatientError::InvalidLegLength { segment, value });
            }
        }
        Ok(Self { thigh, shank })
    }

    /// Knee and heel positions for the hip at `hip`, thigh absolute angle `rho1` and knee angle
    /// `rho2` (relative to the thigh, positive in flexion): the paper's Eq. 6 without the L6
    /// offset, knee = hip + T e(ρ1), heel = knee + S e(ρ1 + ρ2).
    pub fn knee_and_heel(&self, hip: [f64; 2], rho1: f64, rho2: f64) -> ([f64; 2], [f64; 2]) {
        let knee = [
            hip[0] + self.thigh * rho1.cos(),
            hip[1] + self.thigh * rho1.sin(),
        ];
        let shank_angle = rho1 + rho2;
        let heel = [
            knee[0] + self.shank * shank_angle.cos(),
            knee[1] + self.shank * shank_angle.sin(),
        ];
        (knee, heel)
    }
}

/// Something the therapist should see, recorded with the estimate rather than printed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum PatientWarning {
    /// BMI outside [`NORMAL_BMI_RANGE`]: the tables describe normal-weight adults.
    BmiOutsideNormal { bmi: f64 },
    /// A height outside [`DESIGN_HEIGHT_RANGE_M`] accepted because it was forced.
    HeightForced { height_m: f64 },
    /// A measured length far from the table's estimate (errata 8: the paper's 0.32 m leg).
    MeasuredLengthDeviates {
        segment: SegmentName,
        measured_m: f64,
        table_m: f64,
    },
}

impl std::fmt::Display for PatientWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PatientWarning::BmiOutsideNormal { bmi } => write!(
                f,
                "BMI {bmi:.1} is outside the normal range {}–{}: segment masses from the table \
                 may be off",
                NORMAL_BMI_RANGE.0, NORMAL_BMI_RANGE.1
            ),
            PatientWarning::HeightForced { height_m } => write!(
                f,
                "height {height_m:.3} m is outside the device's design range {}–{} m (forced)",
                DESIGN_HEIGHT_RANGE_M.0, DESIGN_HEIGHT_RANGE_M.1
            ),
            PatientWarning::MeasuredLengthDeviates {
                segment,
                measured_m,
                table_m,
            } => write!(
                f,
                "measured {segment} {measured_m:.3} m differs from the table's {table_m:.3} m by \
                 {:+.0} %",
                100.0 * (measured_m / table_m - 1.0)
            ),
        }
    }
}

/// Why a patient estimate was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PatientError {
    #[error("{field} must be a finite number, got {value}")]
    NonFinite { field: &'static str, value: f64 },
    #[error(
        "height {height_m} m is outside the device's design range {}–{} m; force it to proceed",
        DESIGN_HEIGHT_RANGE_M.0,
        DESIGN_HEIGHT_RANGE_M.1
    )]
    HeightOutsideDesignRange { height_m: f64 },
    #[error(
        "height {height_m} m is not a plausible adult height ({}–{} m), even when forced",
        PLAUSIBLE_HEIGHT_RANGE_M.0,
        PLAUSIBLE_HEIGHT_RANGE_M.1
    )]
    HeightImplausible { height_m: f64 },
    #[error(
        "body mass {mass_kg} kg is not plausible ({}–{} kg)",
        PLAUSIBLE_BODY_MASS_RANGE_KG.0,
        PLAUSIBLE_BODY_MASS_RANGE_KG.1
    )]
    BodyMassImplausible { mass_kg: f64 },
    #[error(
        "measured {segment} {value_m} m must be positive and below half the height ({limit_m} m)"
    )]
    MeasuredLengthInvalid {
        segment: SegmentName,
        value_m: f64,
        limit_m: f64,
    },
    #[error("the de Leva 1996 table is sex-specific: give the patient's sex")]
    SexRequired,
    #[error("{segment} length must be finite and positive, got {value}")]
    InvalidLegLength { segment: &'static str, value: f64 },
}

/// The estimated leg of one patient.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Patient {
    pub height_m: f64,
    pub body_mass_kg: f64,
    pub sex: Option<Sex>,
    pub table: AnthropometricTable,
    pub bmi: f64,
    /// Hip–knee.
    pub thigh: Segment,
    /// Knee–heel, foot included.
    pub shank: Segment,
    /// Knee–ankle, m (the anatomical leg; part of the shank).
    pub leg_length_m: f64,
    /// Ankle–heel, m (the rest of the shank).
    pub ankle_height_m: f64,
    pub warnings: Vec<PatientWarning>,
}

/// Fractions of one table for one sex.
struct TableRow {
    thigh_length: f64,
    thigh_mass: f64,
    thigh_com: f64,
    thigh_gyration: f64,
    leg_length: f64,
    shank: ShankRow,
}

enum ShankRow {
    /// Winter's leg + foot row: one body, fractions of the knee–ankle length.
    LegAndFoot { mass: f64, com: f64, gyration: f64 },
    /// de Leva: shank and foot separately; the foot is lumped in by the parallel-axis theorem.
    ShankPlusFoot {
        shank_mass: f64,
        shank_com: f64,
        shank_gyration: f64,
        foot_length: f64,
        foot_mass: f64,
        foot_gyration: f64,
    },
}

impl TableRow {
    fn of(table: AnthropometricTable, sex: Option<Sex>) -> Result<Self, PatientError> {
        Ok(match table {
            AnthropometricTable::WinterDempster => TableRow {
                thigh_length: 0.245,
                thigh_mass: 0.100,
                thigh_com: 0.433,
                thigh_gyration: 0.323,
                leg_length: 0.246,
                shank: ShankRow::LegAndFoot {
                    mass: 0.061,
                    com: 0.606,
                    gyration: 0.416,
                },
            },
            AnthropometricTable::DeLeva1996 => match sex.ok_or(PatientError::SexRequired)? {
                Sex::Male => TableRow {
                    thigh_length: 422.2 / 1741.0,
                    thigh_mass: 0.1416,
                    thigh_com: 0.4095,
                    thigh_gyration: 0.329,
                    leg_length: 434.0 / 1741.0,
                    shank: ShankRow::ShankPlusFoot {
                        shank_mass: 0.0433,
                        shank_com: 0.4459,
                        shank_gyration: 0.249,
                        foot_length: 258.1 / 1741.0,
                        foot_mass: 0.0137,
                        foot_gyration: 0.245,
                    },
                },
                Sex::Female => TableRow {
                    thigh_length: 368.5 / 1735.0,
                    thigh_mass: 0.1478,
                    thigh_com: 0.3612,
                    thigh_gyration: 0.364,
                    leg_length: 432.3 / 1735.0,
                    shank: ShankRow::ShankPlusFoot {
                        shank_mass: 0.0481,
                        shank_com: 0.4416,
                        shank_gyration: 0.267,
                        foot_length: 228.3 / 1735.0,
                        foot_mass: 0.0129,
                        foot_gyration: 0.279,
                    },
                },
            },
        })
    }
}

impl PatientSpec {
    /// A patient known by height (m) and body mass (kg); the Winter/Dempster table by default.
    pub fn new(height_m: f64, body_mass_kg: f64) -> Self {
        Self {
            height_m,
            body_mass_kg,
            sex: None,
            table: AnthropometricTable::default(),
            measured: MeasuredLengths::default(),
            force_height: false,
        }
    }

    pub fn sex(mut self, sex: Sex) -> Self {
        self.sex = Some(sex);
        self
    }

    pub fn table(mut self, table: AnthropometricTable) -> Self {
        self.table = table;
        self
    }

    pub fn measured_thigh(mut self, length_m: f64) -> Self {
        self.measured.thigh_m = Some(length_m);
        self
    }

    /// The knee–ankle length.
    pub fn measured_leg(mut self, length_m: f64) -> Self {
        self.measured.leg_m = Some(length_m);
        self
    }

    pub fn measured_ankle_height(mut self, length_m: f64) -> Self {
        self.measured.ankle_height_m = Some(length_m);
        self
    }

    /// Accept a height outside the device's design range (recorded as a warning).
    pub fn force_height(mut self) -> Self {
        self.force_height = true;
        self
    }

    /// Estimates the leg; refuses heights outside the design range unless forced.
    pub fn build(&self) -> Result<Patient, PatientError> {
        Patient::estimate(self)
    }
}

impl Patient {
    fn estimate(spec: &PatientSpec) -> Result<Patient, PatientError> {
        let h = finite("height", spec.height_m)?;
        let m = finite("body mass", spec.body_mass_kg)?;
        if !(PLAUSIBLE_HEIGHT_RANGE_M.0..=PLAUSIBLE_HEIGHT_RANGE_M.1).contains(&h) {
            return Err(PatientError::HeightImplausible { height_m: h });
        }
        if !(PLAUSIBLE_BODY_MASS_RANGE_KG.0..=PLAUSIBLE_BODY_MASS_RANGE_KG.1).contains(&m) {
            return Err(PatientError::BodyMassImplausible { mass_kg: m });
        }
        let mut warnings = Vec::new();
        if !(DESIGN_HEIGHT_RANGE_M.0..=DESIGN_HEIGHT_RANGE_M.1).contains(&h) {
            if !spec.force_height {
                return Err(PatientError::HeightOutsideDesignRange { height_m: h });
            }
            warnings.push(PatientWarning::HeightForced { height_m: h });
        }
        let bmi = m / (h * h);
        if !(NORMAL_BMI_RANGE.0..=NORMAL_BMI_RANGE.1).contains(&bmi) {
            warnings.push(PatientWarning::BmiOutsideNormal { bmi });
        }

        let row = TableRow::of(spec.table, spec.sex)?;
        let thigh_length = choose_length(
            SegmentName::Thigh,
            row.thigh_length * h,
            spec.measured.thigh_m,
            h,
            &mut warnings,
        )?;
        let leg_length = choose_length(
            SegmentName::Leg,
            row.leg_length * h,
            spec.measured.leg_m,
            h,
            &mut warnings,
        )?;
        let ankle_height = choose_length(
            SegmentName::AnkleHeight,
            ANKLE_HEIGHT_FRACTION * h,
            spec.measured.ankle_height_m,
            h,
            &mut warnings,
        )?;

        let thigh_mass = row.thigh_mass * m;
        let thigh = Segment {
            length: thigh_length,
            mass: thigh_mass,
            com: row.thigh_com * thigh_length,
            inertia: thigh_mass * (row.thigh_gyration * thigh_length).powi(2),
        };
        let shank_length = leg_length + ankle_height;
        let shank = match row.shank {
            ShankRow::LegAndFoot {
                mass,
                com,
                gyration,
            } => {
                let mass = mass * m;
                Segment {
                    length: shank_length,
                    mass,
                    com: com * leg_length,
                    inertia: mass * (gyration * leg_length).powi(2),
                }
            }
            ShankRow::ShankPlusFoot {
                shank_mass,
                shank_com,
                shank_gyration,
                foot_length,
                foot_mass,
                foot_gyration,
            } => {
                let (ms, cs, is) = (
                    shank_mass * m,
                    shank_com * leg_length,
                    shank_mass * m * (shank_gyration * leg_length).powi(2),
                );
                let (mf, cf, i_f) = (
                    foot_mass * m,
                    leg_length + 0.5 * ankle_height,
                    foot_mass * m * (foot_gyration * foot_length * h).powi(2),
                );
                let mass = ms + mf;
                let com = (ms * cs + mf * cf) / mass;
                Segment {
                    length: shank_length,
                    mass,
                    com,
                    inertia: is + ms * (cs - com).powi(2) + i_f + mf * (cf - com).powi(2),
                }
            }
        };

        Ok(Patient {
            height_m: h,
            body_mass_kg: m,
            sex: spec.sex,
            table: spec.table,
            bmi,
            thigh,
            shank,
            leg_length_m: leg_length,
            ankle_height_m: ankle_height,
            warnings,
        })
    }

    /// The lengths the routines and the leg kinematics need.
    pub fn leg_geometry(&self) -> LegGeometry {
        LegGeometry {
            thigh: self.thigh.length,
            shank: self.shank.length,
        }
    }

    /// The leg spec's runtime parameters, by name, in the spec's order.
    pub fn spec_parameters(&self) -> [(&'static str, f64); 8] {
        [
            ("thigh_length", self.thigh.length),
            ("shank_length", self.shank.length),
            ("thigh_mass", self.thigh.mass),
            ("shank_mass", self.shank.mass),
            ("thigh_com", self.thigh.com),
            ("shank_com", self.shank.com),
            ("thigh_inertia", self.thigh.inertia),
            ("shank_inertia", self.shank.inertia),
        ]
    }
}

fn finite(field: &'static str, value: f64) -> Result<f64, PatientError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(PatientError::NonFinite { field, value })
    }
}

/// The measured length if given (validated, and compared with the table), else the table's.
fn choose_length(
    segment: SegmentName,
    table_m: f64,
    measured: Option<f64>,
    height_m: f64,
    warnings: &mut Vec<PatientWarning>,
) -> Result<f64, PatientError> {
    let Some(value_m) = measured else {
        return Ok(table_m);
    };
    let limit_m = 0.5 * height_m;
    if !value_m.is_finite() || value_m <= 0.0 || value_m >= limit_m {
        return Err(PatientError::MeasuredLengthInvalid {
            segment,
            value_m,
            limit_m,
        });
    }
    if (value_m / table_m - 1.0).abs() > MEASURED_LENGTH_TOLERANCE {
        warnings.push(PatientWarning::MeasuredLengthDeviates {
            segment,
            measured_m: value_m,
            table_m,
        });
    }
    Ok(value_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn winter_figures_for_the_reference_adult() {
        let p = PatientSpec::new(1.75, 75.0).build().unwrap();
        assert!((p.thigh.length - 0.42875).abs() < 1e-12);
        assert!((p.thigh.mass - 7.5).abs() < 1e-12);
        assert!((p.thigh.inertia - 0.1438).abs() < 5e-4);
        assert!((p.shank.mass - 4.575).abs() < 1e-12);
        assert!((p.shank.com - 0.261).abs() < 5e-4);
        assert!((p.shank.length - 0.285 * 1.75).abs() < 1e-12);
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    }

    #[test]
    fn de_leva_needs_a_sex() {
        let err = PatientSpec::new(1.75, 75.0)
            .table(AnthropometricTable::DeLeva1996)
            .build()
            .unwrap_err();
        assert_eq!(err, PatientError::SexRequired);
    }

    #[test]
    fn lumped_shank_com_lies_between_its_parts() {
        let p = PatientSpec::new(1.75, 75.0)
            .table(AnthropometricTable::DeLeva1996)
            .sex(Sex::Male)
            .build()
            .unwrap();
        let leg = p.leg_length_m;
        assert!(p.shank.com > 0.4459 * leg && p.shank.com < leg + 0.5 * p.ankle_height_m);
    }
}
