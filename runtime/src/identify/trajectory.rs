//! Reading a session's `trajectory.csv` for identification: columns found by name, in either
//! spelling the runtime writes or will write (`q1` or `q1_rad`, `qd1` or `qd1_rad_s`,
//! `tau_link1` or `tau_link1_nm`, `t` or `t_s`), every cell checked: a missing column, an
//! unparsable or non-finite number is an error naming the file, the line and the column. The
//! encoders' readings (`motor1_rad`, `deflection1_rad`, …) are read when the file has them
//! (sessions recorded before they were written do not); [`Trajectory::deflection`] refuses,
//! naming the file and the columns, where they are needed and missing.

use std::path::Path;

use super::IdentifyError;

/// The samples identification reads, in time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    pub t: Vec<f64>,
    /// Q1 Q2 Q3 Q4 ρ1 ρ2 as recorded (the passive ones are only a guess for the loop solve).
    pub q: Vec<[f64; 6]>,
    pub qd_a: Vec<[f64; 2]>,
    /// The link-side (spring) torques.
    pub tau_link: Vec<[f64; 2]>,
    /// The patient's knee torque on ρ2 (0 when the file has no such column).
    pub knee_torque: Vec<f64>,
    /// Whether the controller was following the routine (`mode` = `running`; every row when
    /// the file has no mode column). Elsewhere brakes may hold the links.
    pub running: Vec<bool>,
    /// The motor encoders' readings (gearbox output), when the file has them.
    pub motor: Option<Vec<[f64; 2]>>,
    /// The spring deflection encoders' readings, when the file has them.
    pub deflection: Option<Vec<[f64; 2]>>,
    /// The file read, for errors.
    pub file: String,
}

impl Trajectory {
    /// The usable samples k (every sample from k − h to k + h running, time increasing) with
    /// q̈_a by central differences of the recorded q̇_a over ±h samples, as a real session
    /// would have it: what every identification here regresses on.
    pub fn accelerations(&self, h: usize) -> impl Iterator<Item = (usize, [f64; 2])> + '_ {
        (h..self.t.len().saturating_sub(h)).filter_map(move |k| {
            if !(k - h..=k + h).all(|i| self.running[i]) {
                return None;
            }
            let dt = self.t[k + h] - self.t[k - h];
            if dt.is_nan() || dt <= 0.0 {
                return None;
            }
            let qdd_a = std::array::from_fn(|i| (self.qd_a[k + h][i] - self.qd_a[k - h][i]) / dt);
            Some((k, qdd_a))
        })
    }

    /// The spring encoders' readings, or an error naming the file and the missing columns.
    pub fn deflection(&self) -> Result<&[[f64; 2]], IdentifyError> {
        self.deflection
            .as_deref()
            .ok_or_else(|| IdentifyError::Input {
                place: format!("{}:1", self.file),
                reason: format!(
                    "no columns {} in the header (the spring encoders' readings: a session \
                     recorded before they were written cannot identify the springs)",
                    DEFLECTION.map(|n| n[0]).join(", ")
                ),
            })
    }
}

/// The accepted names of each column: the present spelling first, then the one with units.
const T: &[&str] = &["t", "t_s"];
const Q: [&[&str]; 6] = [
    &["q1", "q1_rad"],
    &["q2", "q2_rad"],
    &["q3", "q3_rad"],
    &["q4", "q4_rad"],
    &["rho1", "rho1_rad"],
    &["rho2", "rho2_rad"],
];
const QD: [&[&str]; 2] = [&["qd1", "qd1_rad_s"], &["qd2", "qd2_rad_s"]];
const TAU: [&[&str]; 2] = [
    &["tau_link1", "tau_link1_nm"],
    &["tau_link2", "tau_link2_nm"],
];
const KNEE: &[&str] = &["knee_torque", "knee_torque_nm"];
const MOTOR: [&[&str]; 2] = [&["motor1_rad", "motor1"], &["motor2_rad", "motor2"]];
const DEFLECTION: [&[&str]; 2] = [
    &["deflection1_rad", "deflection1"],
    &["deflection2_rad", "deflection2"],
];
const MODE: &[&str] = &["mode"];

fn find(header: &csv::StringRecord, names: &[&str]) -> Option<usize> {
    header.iter().position(|h| names.contains(&h.trim()))
}

impl Trajectory {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Trajectory, IdentifyError> {
        let file = path.display().to_string();
        let csv_error = |e: csv::Error| IdentifyError::Input {
            place: file.clone(),
            reason: e.to_string(),
        };
        let mut reader = csv::Reader::from_path(path).map_err(csv_error)?;
        let header = reader.headers().map_err(csv_error)?.clone();
        let need = |names: &[&str]| {
            find(&header, names).ok_or_else(|| IdentifyError::Input {
                place: format!("{file}:1"),
                reason: format!("no column {} in the header", names.join(" or ")),
            })
        };
        let t = need(T)?;
        let q: Vec<usize> = Q.iter().map(|n| need(n)).collect::<Result<_, _>>()?;
        let qd: Vec<usize> = QD.iter().map(|n| need(n)).collect::<Result<_, _>>()?;
        let tau: Vec<usize> = TAU.iter().map(|n| need(n)).collect::<Result<_, _>>()?;
        let knee = find(&header, KNEE);
        let mode = find(&header, MODE);
        // Both of a pair or neither: one joint's readings alone are read as none.
        let pair = |names: [&[&str]; 2]| match (find(&header, names[0]), find(&header, names[1])) {
            (Some(a), Some(b)) => Some([a, b]),
            _ => None,
        };
        let motor = pair(MOTOR);
        let deflection = pair(DEFLECTION);
        let mut out = Trajectory {
            motor: motor.map(|_| Vec::new()),
            deflection: deflection.map(|_| Vec::new()),
            file: file.clone(),
            ..Trajectory::default()
        };
        for (row, record) in reader.records().enumerate() {
            // Line 1 is the header.
            let line = row + 2;
            let record = record.map_err(csv_error)?;
            let cell = |c: usize| -> Result<f64, IdentifyError> {
                let text = record.get(c).unwrap_or("").trim();
                let v: f64 = text.parse().map_err(|_| IdentifyError::Input {
                    place: format!("{file}:{line}"),
                    reason: format!("column `{}`: {text:?} is not a number", &header[c]),
                })?;
                if !v.is_finite() {
                    return Err(IdentifyError::Input {
                        place: format!("{file}:{line}"),
                        reason: format!("column `{}`: {v} is not finite", &header[c]),
                    });
                }
                Ok(v)
            };
            out.t.push(cell(t)?);
            let mut qs = [0.0; 6];
            for (k, c) in q.iter().enumerate() {
                qs[k] = cell(*c)?;
            }
            out.q.push(qs);
            out.qd_a.push([cell(qd[0])?, cell(qd[1])?]);
            out.tau_link.push([cell(tau[0])?, cell(tau[1])?]);
            out.knee_torque.push(match knee {
                Some(c) => cell(c)?,
                None => 0.0,
            });
            out.running.push(match mode {
                Some(c) => record.get(c).map(str::trim) == Some("running"),
                None => true,
            });
            if let (Some(c), Some(v)) = (motor, out.motor.as_mut()) {
                v.push([cell(c[0])?, cell(c[1])?]);
            }
            if let (Some(c), Some(v)) = (deflection, out.deflection.as_mut()) {
                v.push([cell(c[0])?, cell(c[1])?]);
            }
        }
        if out.t.len() < 3 {
            return Err(IdentifyError::Input {
                place: file,
                reason: format!("{} samples: identification needs a trajectory", out.t.len()),
            });
        }
        Ok(out)
    }
}
