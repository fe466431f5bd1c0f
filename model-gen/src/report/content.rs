//! What a report prints: every formula as an expression of one arena (the model's, extended
//! with the report's readable forms), keyed by the quantity it is. The document is printed from
//! these expressions and the tests evaluate the very same ones against the generated code, so
//! what a reviewer reads is what was checked.

use super::points::{PointName, Points, is_paper_model, points};
use super::simplify::readable;
use super::svg::{Geometry, geometry};
use crate::emit::rust::{EmitError, op_counts};
use crate::eval::branch;
use crate::mechanics::{DyadShape, LoopSolve, Model};
use crate::sym::{ExprId, OpCounts, SymbolId, SymbolKind};
use model_spec::{AssemblyMode, Kind, ParamKind};
use std::collections::{BTreeMap, HashMap, HashSet};

/// The two points of a cut joint: Φ = p_a − p_b.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Side {
    A,
    B,
}

/// The parts of the half-angle form of a chain's proximal angle (errata 5):
/// q = 2 tan⁻¹(numerator / denominator) + offset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum HalfAnglePart {
    Numerator,
    Denominator,
    Offset,
    /// The radicand of the numerator, ((r1 + r2)² − d₁₂²)(d₁₂² − (r1 − r2)²).
    Discriminant,
}

/// A printed formula: what it is. Indices are model indices (coordinates in model order,
/// bodies, closures, task points and loop steps in spec order, rows of the stacked Φ).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Quantity {
    /// A derived parameter's definition.
    ParameterDefinition {
        parameter: usize,
    },
    ComPosition {
        body: usize,
        axis: usize,
    },
    ComVelocity {
        body: usize,
        axis: usize,
    },
    /// Planar specs: the absolute angular velocity of a body.
    AngularVelocity {
        body: usize,
    },
    KineticEnergy,
    PotentialEnergy,
    /// ∂K/∂q_i in tree coordinates (the paper's dK_i).
    KineticEnergyPartial {
        coordinate: usize,
    },
    MassMatrix {
        row: usize,
        col: usize,
    },
    Coriolis {
        row: usize,
        col: usize,
    },
    /// (C q̇)_i.
    CoriolisForce {
        row: usize,
    },
    Gravity {
        row: usize,
    },
    ClosurePoint {
        closure: usize,
        side: Side,
        axis: usize,
    },
    ClosureResidual {
        row: usize,
    },
    ClosureJacobian {
        row: usize,
        col: usize,
    },
    ClosureBias {
        row: usize,
    },
    /// A dyad's circle centre (`centre` 0 or 1).
    LoopCentre {
        step: usize,
        centre: usize,
        axis: usize,
    },
    LoopRadiusSq {
        step: usize,
        centre: usize,
    },
    /// A dyad's angle formula for its `unknown`-th unknown (raw, before wrapping).
    LoopAngle {
        step: usize,
        unknown: usize,
    },
    /// Normalised determinant of a loop step's passive block of Φ_q.
    ParallelMeasure {
        step: usize,
    },
    TaskPosition {
        task: usize,
        axis: usize,
    },
    TaskJacobian {
        task: usize,
        row: usize,
        col: usize,
    },
    TaskBias {
        task: usize,
        row: usize,
    },
    /// An IK chain's first circle centre (the second is the target).
    IkCentre {
        task: usize,
        chain: usize,
        axis: usize,
    },
    IkRadiusSq {
        task: usize,
        chain: usize,
        centre: usize,
    },
    IkAngle {
        task: usize,
        chain: usize,
        unknown: usize,
    },
    HalfAngle {
        task: usize,
        chain: usize,
        part: HalfAnglePart,
    },
    SerialMeasure {
        task: usize,
        chain: usize,
    },
    /// Σ_r (Φ_q)_{r,i} λ_r for a passive coordinate i.
    ConstraintLhs {
        coordinate: usize,
    },
    /// Σ_j M_ij q̈_j + (C q̇)_i + G_i for a passive coordinate i.
    ConstraintRhs {
        coordinate: usize,
    },
}

/// How one loop step finds its passive coordinates.
#[derive(Debug, Clone)]
pub enum LoopRecipe {
    /// Circle intersection (mechanics/dyad.rs); `sign` is the sign of h in the spec's
    /// assembly mode.
    Dyad {
        closure: usize,
        shape: DyadShape,
        unknowns: [usize; 2],
        point: [SymbolId; 2],
        mode: AssemblyMode,
        sign: f64,
    },
    /// Newton on the rows of Φ of these closures, for these unknowns.
    Newton {
        closures: Vec<usize>,
        rows: Vec<usize>,
        unknowns: Vec<usize>,
    },
}

impl LoopRecipe {
    pub fn unknowns(&self) -> Vec<usize> {
        match self {
            LoopRecipe::Dyad { unknowns, .. } => unknowns.to_vec(),
            LoopRecipe::Newton { unknowns, .. } => unknowns.clone(),
        }
    }
}

/// One chain of a task point's closed-form inverse kinematics.
#[derive(Debug, Clone)]
pub struct IkRecipe {
    pub body: String,
    pub unknowns: [usize; 2],
    pub point: [SymbolId; 2],
    pub mode: AssemblyMode,
    /// True when the mode is the spec's; false when it defaults to positive.
    pub mode_from_spec: bool,
    pub sign: f64,
}

/// How the report writes a symbol it introduces, and what the symbol means.
#[derive(Debug, Clone)]
pub struct Override {
    pub tex: String,
    pub meaning: String,
}

/// The point a loop step's circle intersection solves for: the pinned point of a split dyad,
/// the middle joint of a serial one.
pub fn loop_point<'p>(model: &Model, points: &'p Points, recipe: &LoopRecipe) -> &'p PointName {
    match recipe {
        LoopRecipe::Dyad {
            closure,
            shape: DyadShape::Split,
            ..
        } => &points.closures[*closure],
        LoopRecipe::Dyad { unknowns, .. } => &points.joints[model.coordinates[unknowns[1]].joint],
        // Newton steps have no named point: the first cut joint's stands in.
        LoopRecipe::Newton { closures, .. } => &points.closures[closures[0]],
    }
}

/// The content of a report.
#[derive(Debug, Clone)]
pub struct Report {
    pub model: Model,
    /// Every parameter's value (runtime ones at their defaults).
    pub values: BTreeMap<String, f64>,
    /// Symbols of parameters validated > 0.
    pub positive: HashSet<SymbolId>,
    formulas: BTreeMap<Quantity, ExprId>,
    pub loops: Vec<LoopRecipe>,
    /// Per task point: its IK chains, when it has closed-form IK.
    pub ik: Vec<Option<Vec<IkRecipe>>>,
    /// IK target symbols per task point.
    pub targets: Vec<[SymbolId; 2]>,
    /// The closure multipliers λ_r (one symbol per row of Φ).
    pub multipliers: Vec<SymbolId>,
    /// How the report writes the symbols it introduces (dyad points, targets, λ).
    pub overrides: HashMap<SymbolId, Override>,
    /// Names of the mechanism's points (joints and cut joints).
    pub points: Points,
    /// Op counts of each emitted function, in emission order.
    pub op_counts: Vec<(String, OpCounts)>,
    /// Positions to draw (symbolic, evaluated at the reference pose).
    pub geometry: Geometry,
}

impl Report {
    /// Collects every formula of `model` in its readable form.
    pub fn build(model: &Model) -> Result<Report, EmitError> {
        let op_counts = op_counts(model)?;
        let mut model = model.clone();
        let linkage = model.linkage.clone();
        let values = linkage
            .parameter_values(&Default::default())
            .unwrap_or_default();
        let positive: HashSet<SymbolId> = model
            .parameters
            .iter()
            .zip(&linkage.parameters)
            .filter(|(_, p)| p.positive && !matches!(p.kind, ParamKind::Derived { .. }))
            .map(|(s, _)| s.sym)
            .collect();
        let mut formulas: BTreeMap<Quantity, ExprId> = BTreeMap::new();
        let n = model.n();
        let planar = linkage.kind == Kind::Planar;
        let dims = if planar { 2 } else { 3 };
        {
            let arena = &mut model.arena;
            let mut put = |q: Quantity, e: ExprId, arena: &mut crate::sym::Arena| {
                let r = readable(arena, e, &positive);
                formulas.insert(q, r);
            };
            for (i, p) in model.parameters.iter().enumerate() {
                if let Some(def) = p.definition {
                    put(Quantity::ParameterDefinition { parameter: i }, def, arena);
                }
            }
            let chain: Vec<(SymbolId, SymbolId, SymbolId)> = model
                .coordinates
                .iter()
                .map(|c| (c.q, c.qd, c.qdd))
                .collect();
            let dynamics = model.dynamics.clone();
            for (b, com) in dynamics.com.iter().enumerate() {
                for (axis, x) in com.iter().enumerate().take(dims) {
                    put(Quantity::ComPosition { body: b, axis }, *x, arena);
                    let v = arena.time_derivative(*x, &chain);
                    let v = arena.expand(v);
                    put(Quantity::ComVelocity { body: b, axis }, v, arena);
                }
                if planar && let Some(angle) = model.tree.bodies[b].angle {
                    let w = arena.time_derivative(angle, &chain);
                    let w = arena.expand(w);
                    put(Quantity::AngularVelocity { body: b }, w, arena);
                }
            }
            put(Quantity::KineticEnergy, dynamics.kinetic_energy, arena);
            put(Quantity::PotentialEnergy, dynamics.potential_energy, arena);
            for (i, c) in model.coordinates.iter().enumerate() {
                let d = arena.diff(dynamics.kinetic_energy, c.q);
                let d = arena.expand(d);
                put(Quantity::KineticEnergyPartial { coordinate: i }, d, arena);
            }
            for i in 0..n {
                for j in 0..n {
                    if j >= i {
                        let m = dynamics.mass_matrix[i][j];
                        put(Quantity::MassMatrix { row: i, col: j }, m, arena);
                    }
                    put(
                        Quantity::Coriolis { row: i, col: j },
                        dynamics.coriolis[i][j],
                        arena,
                    );
                }
                let terms: Vec<ExprId> = (0..n)
                    .map(|j| {
                        let v = arena.sym(model.coordinates[j].qd);
                        arena.mul2(dynamics.coriolis[i][j], v)
                    })
                    .collect();
                let cq = arena.add(&terms);
                let cq = arena.expand(cq);
                put(Quantity::CoriolisForce { row: i }, cq, arena);
                put(Quantity::Gravity { row: i }, dynamics.gravity[i], arena);
            }
            let closures = model.closures.clone();
            for (k, (pa, pb)) in closures.points.iter().enumerate() {
                for axis in 0..dims {
                    put(
                        Quantity::ClosurePoint {
                            closure: k,
                            side: Side::A,
                            axis,
                        },
                        pa[axis],
                        arena,
                    );
                    put(
                        Quantity::ClosurePoint {
                            closure: k,
                            side: Side::B,
                            axis,
                        },
                        pb[axis],
                        arena,
                    );
                }
            }
            for (r, phi) in closures.residual.iter().enumerate() {
                put(Quantity::ClosureResidual { row: r }, *phi, arena);
                put(Quantity::ClosureBias { row: r }, closures.bias[r], arena);
                for col in 0..n {
                    put(
                        Quantity::ClosureJacobian { row: r, col },
                        closures.jacobian[r][col],
                        arena,
                    );
                }
            }
        }
        let mut loops = Vec::new();
        for (step, s) in model.loops.clone().iter().enumerate() {
            let arena = &mut model.arena;
            let (rows, mut cols): (Vec<usize>, Vec<usize>) = match s {
                LoopSolve::Dyad {
                    closure,
                    dyad,
                    mode,
                } => {
                    let parts = [
                        (
                            Quantity::LoopCentre {
                                step,
                                centre: 0,
                                axis: 0,
                            },
                            dyad.centre1[0],
                        ),
                        (
                            Quantity::LoopCentre {
                                step,
                                centre: 0,
                                axis: 1,
                            },
                            dyad.centre1[1],
                        ),
                        (
                            Quantity::LoopCentre {
                                step,
                                centre: 1,
                                axis: 0,
                            },
                            dyad.centre2[0],
                        ),
                        (
                            Quantity::LoopCentre {
                                step,
                                centre: 1,
                                axis: 1,
                            },
                            dyad.centre2[1],
                        ),
                        (Quantity::LoopRadiusSq { step, centre: 0 }, dyad.radius1_sq),
                        (Quantity::LoopRadiusSq { step, centre: 1 }, dyad.radius2_sq),
                        (Quantity::LoopAngle { step, unknown: 0 }, dyad.angles[0]),
                        (Quantity::LoopAngle { step, unknown: 1 }, dyad.angles[1]),
                    ];
                    for (q, e) in parts {
                        let r = readable(arena, e, &positive);
                        formulas.insert(q, r);
                    }
                    loops.push(LoopRecipe::Dyad {
                        closure: *closure,
                        shape: dyad.shape,
                        unknowns: dyad.unknowns,
                        point: dyad.x_symbols,
                        mode: *mode,
                        sign: branch(*mode).dyad_side(dyad.positive_is_plus),
                    });
                    (s.rows(&model.closures.rows), s.unknowns())
                }
                LoopSolve::Newton {
                    closures, unknowns, ..
                } => {
                    let rows = s.rows(&model.closures.rows);
                    loops.push(LoopRecipe::Newton {
                        closures: closures.clone(),
                        rows: rows.clone(),
                        unknowns: unknowns.clone(),
                    });
                    (rows, unknowns.clone())
                }
            };
            cols.sort_unstable();
            let block: Vec<Vec<ExprId>> = rows
                .iter()
                .map(|r| {
                    cols.iter()
                        .map(|c| model.closures.jacobian[*r][*c])
                        .collect()
                })
                .collect();
            if let Some(m) = normalized_determinant(arena, &block) {
                let r = readable(arena, m, &positive);
                formulas.insert(Quantity::ParallelMeasure { step }, r);
            }
        }
        let mut ik: Vec<Option<Vec<IkRecipe>>> = Vec::new();
        let mut targets = Vec::new();
        for (t, task) in model.tasks.clone().iter().enumerate() {
            let arena = &mut model.arena;
            for (axis, x) in task.position.iter().enumerate() {
                put_readable(
                    arena,
                    &mut formulas,
                    &positive,
                    Quantity::TaskPosition { task: t, axis },
                    *x,
                );
                put_readable(
                    arena,
                    &mut formulas,
                    &positive,
                    Quantity::TaskBias { task: t, row: axis },
                    task.bias[axis],
                );
                for col in 0..n {
                    put_readable(
                        arena,
                        &mut formulas,
                        &positive,
                        Quantity::TaskJacobian {
                            task: t,
                            row: axis,
                            col,
                        },
                        task.jacobian[axis][col],
                    );
                }
            }
            targets.push(task.target);
            let chains = task.ik.as_ref().map(|chains| {
                chains
                    .iter()
                    .enumerate()
                    .map(|(c, chain)| {
                        let dy = &chain.dyad;
                        let parts = [
                            (
                                Quantity::IkCentre {
                                    task: t,
                                    chain: c,
                                    axis: 0,
                                },
                                dy.centre1[0],
                            ),
                            (
                                Quantity::IkCentre {
                                    task: t,
                                    chain: c,
                                    axis: 1,
                                },
                                dy.centre1[1],
                            ),
                            (
                                Quantity::IkRadiusSq {
                                    task: t,
                                    chain: c,
                                    centre: 0,
                                },
                                dy.radius1_sq,
                            ),
                            (
                                Quantity::IkRadiusSq {
                                    task: t,
                                    chain: c,
                                    centre: 1,
                                },
                                dy.radius2_sq,
                            ),
                            (
                                Quantity::IkAngle {
                                    task: t,
                                    chain: c,
                                    unknown: 0,
                                },
                                dy.angles[0],
                            ),
                            (
                                Quantity::IkAngle {
                                    task: t,
                                    chain: c,
                                    unknown: 1,
                                },
                                dy.angles[1],
                            ),
                            (
                                Quantity::SerialMeasure { task: t, chain: c },
                                chain.serial_measure,
                            ),
                        ];
                        for (q, e) in parts {
                            put_readable(arena, &mut formulas, &positive, q, e);
                        }
                        let spec_mode = linkage.task_points[t].working_modes.get(c).copied();
                        let mode = spec_mode.unwrap_or(AssemblyMode::Positive);
                        let sign = branch(mode).dyad_side(dy.positive_is_plus);
                        let [num, den, offset, disc] =
                            half_angle(arena, dy, task.target, sign, &positive);
                        for (part, e) in [
                            (HalfAnglePart::Numerator, num),
                            (HalfAnglePart::Denominator, den),
                            (HalfAnglePart::Offset, offset),
                            (HalfAnglePart::Discriminant, disc),
                        ] {
                            formulas.insert(
                                Quantity::HalfAngle {
                                    task: t,
                                    chain: c,
                                    part,
                                },
                                e,
                            );
                        }
                        IkRecipe {
                            body: chain.body.clone(),
                            unknowns: dy.unknowns,
                            point: dy.x_symbols,
                            mode,
                            mode_from_spec: spec_mode.is_some(),
                            sign,
                        }
                    })
                    .collect()
            });
            ik.push(chains);
        }
        let points = points(&model);
        // Each symbol the report introduces, with what it means (for the symbol table): the
        // solved point of each circle intersection is written as the mechanism point it is.
        let mut overrides: HashMap<SymbolId, Override> = HashMap::new();
        let mut name_point = |xy: [SymbolId; 2], p: &PointName| {
            for (s, tex, axis) in [(xy[0], &p.x, "x"), (xy[1], &p.y, "y")] {
                overrides.insert(
                    s,
                    Override {
                        tex: tex.clone(),
                        meaning: format!("{axis} of {}", p.meaning),
                    },
                );
            }
        };
        for l in &loops {
            if let LoopRecipe::Dyad { point, .. } = l {
                name_point(*point, loop_point(&model, &points, l));
            }
        }
        for chain in ik.iter().flatten().flatten() {
            let joint = model.coordinates[chain.unknowns[1]].joint;
            name_point(chain.point, &points.joints[joint]);
        }
        let paper = is_paper_model(&model);
        for (t, target) in targets.iter().enumerate() {
            let task = &linkage.task_points[t].name;
            let foot = paper && task == "foot";
            for (s, tex, axis) in [(target[0], "X_{e}", "x"), (target[1], "Y_{e}", "y")] {
                let meaning = match foot {
                    // The target of the foot is where the foot is: the paper's (X_e, Y_e).
                    true => format!("{axis} of {}", points.closures[0].meaning),
                    false => format!("{axis} of the inverse-kinematics target of `{task}`"),
                };
                overrides.insert(
                    s,
                    Override {
                        tex: tex.into(),
                        meaning,
                    },
                );
            }
        }
        let multipliers: Vec<SymbolId> = (0..model.nc())
            .map(|r| {
                let s = model
                    .arena
                    .declare(&format!("report_lambda_{}", r + 1), SymbolKind::Other);
                overrides.insert(
                    s,
                    Override {
                        tex: format!("\\lambda_{{{}}}", r + 1),
                        meaning: format!("cut-joint force, row {} of Phi", r + 1),
                    },
                );
                s
            })
            .collect();
        {
            let na = model.na();
            let arena = &mut model.arena;
            let dynamics = model.dynamics.clone();
            for i in na..n {
                let lhs: Vec<ExprId> = multipliers
                    .iter()
                    .enumerate()
                    .map(|(r, l)| {
                        let l = arena.sym(*l);
                        arena.mul2(model.closures.jacobian[r][i], l)
                    })
                    .collect();
                let lhs = arena.add(&lhs);
                let lhs = arena.expand(lhs);
                put_readable(
                    arena,
                    &mut formulas,
                    &positive,
                    Quantity::ConstraintLhs { coordinate: i },
                    lhs,
                );
                let mut rhs: Vec<ExprId> = Vec::new();
                for j in 0..n {
                    let (a, v) = (
                        arena.sym(model.coordinates[j].qdd),
                        arena.sym(model.coordinates[j].qd),
                    );
                    rhs.push(arena.mul2(dynamics.mass_matrix[i][j], a));
                    rhs.push(arena.mul2(dynamics.coriolis[i][j], v));
                }
                rhs.push(dynamics.gravity[i]);
                let rhs = arena.add(&rhs);
                let rhs = arena.expand(rhs);
                put_readable(
                    arena,
                    &mut formulas,
                    &positive,
                    Quantity::ConstraintRhs { coordinate: i },
                    rhs,
                );
            }
        }
        let geometry = geometry(&mut model);
        Ok(Report {
            multipliers,
            points,
            overrides,
            model,
            values,
            positive,
            formulas,
            loops,
            ik,
            targets,
            op_counts,
            geometry,
        })
    }

    /// The expression printed for `q`, if the report has one.
    pub fn expr(&self, q: Quantity) -> Option<ExprId> {
        self.formulas.get(&q).copied()
    }

    /// Every printed formula.
    pub fn formulas(&self) -> impl Iterator<Item = (Quantity, ExprId)> + '_ {
        self.formulas.iter().map(|(q, e)| (*q, *e))
    }

    /// Midpoint of a coordinate's limits (0 without limits): where its angle is wrapped to and
    /// where the reference pose puts it.
    pub fn limit_midpoint(&self, coordinate: usize) -> f64 {
        let j = self.model.coordinates[coordinate].joint;
        self.model.linkage.joints[j]
            .limits
            .map(|(a, b)| 0.5 * (a + b))
            .unwrap_or(0.0)
    }

    /// Whether the coordinate of index `i` is a revolute joint's angle.
    pub fn is_angle(&self, i: usize) -> bool {
        let j = self.model.coordinates[i].joint;
        self.model.linkage.joints[j].joint_type == model_spec::JointType::Revolute
    }

    /// Kind of a symbol (for evaluation).
    pub fn symbol_kind(&self, s: SymbolId) -> SymbolKind {
        self.model.arena.symbol(s).kind
    }
}

fn put_readable(
    arena: &mut crate::sym::Arena,
    formulas: &mut BTreeMap<Quantity, ExprId>,
    positive: &HashSet<SymbolId>,
    q: Quantity,
    e: ExprId,
) {
    let r = readable(arena, e, positive);
    formulas.insert(q, r);
}

/// det(B) / Π‖columns of B‖ for a block of up to 3×3 (larger blocks are left to the numeric
/// code and not printed).
fn normalized_determinant(arena: &mut crate::sym::Arena, b: &[Vec<ExprId>]) -> Option<ExprId> {
    let k = b.len();
    if k == 0 || k > 3 || b.iter().any(|r| r.len() != k) {
        return None;
    }
    let det = match k {
        1 => b[0][0],
        2 => {
            let ad = arena.mul2(b[0][0], b[1][1]);
            let bc = arena.mul2(b[0][1], b[1][0]);
            arena.sub(ad, bc)
        }
        _ => {
            let mut terms = Vec::new();
            for (c, sign) in [(0usize, 1i64), (1, -1), (2, 1)] {
                let (c1, c2) = match c {
                    0 => (1, 2),
                    1 => (0, 2),
                    _ => (0, 1),
                };
                let a = arena.mul2(b[1][c1], b[2][c2]);
                let d = arena.mul2(b[1][c2], b[2][c1]);
                let minor = arena.sub(a, d);
                let s = arena.int(sign);
                terms.push(arena.mul(&[s, b[0][c], minor]));
            }
            arena.add(&terms)
        }
    };
    let det = arena.expand(det);
    let mut norms = Vec::new();
    for c in 0..k {
        let squares: Vec<ExprId> = b.iter().map(|row| arena.pow(row[c], 2)).collect();
        let s = arena.add(&squares);
        let s = arena.expand(s);
        norms.push(arena.sqrt(s));
    }
    let denominator = arena.mul(&norms);
    let m = arena.div(det, denominator);
    Some(arena.expand(m))
}

/// The half-angle form of a chain's proximal angle (errata 5, the paper's Eq. 9 corrected):
/// with (X′, Y′) = target − C1 and d₁₂² = X′² + Y′² (printed as u_c / v_c, with Δ_c),
/// tan(φ/2) = (2 r1 Y′ ∓ √(((r1 + r2)² − d₁₂²)(d₁₂² − (r1 − r2)²))) / (r1² + 2 r1 X′ − r2² + d₁₂²),
/// φ the direction of the proximal link; the coordinate is φ plus the chain's frame offset.
/// The sign of the root is the sign of h of the same chain's circle intersection: h > 0 puts
/// the elbow X counter-clockwise of C1 → target, so φ is the larger of the two solutions.
fn half_angle(
    arena: &mut crate::sym::Arena,
    dy: &crate::mechanics::Dyad,
    target: [SymbolId; 2],
    sign: f64,
    positive: &HashSet<SymbolId>,
) -> [ExprId; 4] {
    let (tx, ty) = (arena.sym(target[0]), arena.sym(target[1]));
    let xp = arena.sub(tx, dy.centre1[0]);
    let yp = arena.sub(ty, dy.centre1[1]);
    let r1 = arena.sqrt(dy.radius1_sq);
    let r1 = readable(arena, r1, positive);
    let r2 = arena.sqrt(dy.radius2_sq);
    let r2 = readable(arena, r2, positive);
    let (x2, y2) = (arena.pow(xp, 2), arena.pow(yp, 2));
    let rho2 = arena.add2(x2, y2);
    let sum = arena.add2(r1, r2);
    let sum2 = arena.pow(sum, 2);
    let outer = arena.sub(sum2, rho2);
    let diff = arena.sub(r1, r2);
    let diff2 = arena.pow(diff, 2);
    let inner = arena.sub(rho2, diff2);
    let disc = arena.mul2(outer, inner);
    let root = arena.sqrt(disc);
    let s = arena.int(if sign > 0.0 { 1 } else { -1 });
    let two = arena.int(2);
    let a = arena.mul(&[two, r1, yp]);
    let b = arena.mul2(s, root);
    let numerator = arena.add2(a, b);
    let r1sq = arena.pow(r1, 2);
    let r2sq = arena.pow(r2, 2);
    let c = arena.mul(&[two, r1, xp]);
    let nr2 = arena.neg(r2sq);
    let denominator = arena.add(&[r1sq, c, nr2, x2, y2]);
    // Offset: the chain's angle formula minus the direction of X − C1.
    let point = [arena.sym(dy.x_symbols[0]), arena.sym(dy.x_symbols[1])];
    let dx = arena.sub(point[0], dy.centre1[0]);
    let dx = arena.expand(dx);
    let dyy = arena.sub(point[1], dy.centre1[1]);
    let dyy = arena.expand(dyy);
    let direction = arena.atan2(dyy, dx);
    let offset = arena.sub(dy.angles[0], direction);
    let offset = arena.expand(offset);
    let offset = readable(arena, offset, positive);
    [numerator, denominator, offset, disc]
}
