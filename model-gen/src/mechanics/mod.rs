//! From a validated [`Linkage`] to a symbolic [`Model`]: tree kinematics, loop closures and their
//! solve order, Lagrangian dynamics in tree coordinates, task points with their Jacobians and
//! inverse kinematics. What is small and closed-form stays symbolic (M, C, G, Φ, Φ_q, positions);
//! the projection onto the actuated coordinates (S = [I; −Φ_p⁻¹ Φ_a]) is left to fixed-size
//! numeric factorisations in the emitted code, never a symbolic inverse.

pub mod closure;
pub mod crba;
pub mod drives;
pub mod dyad;
pub mod dynamics;
pub mod kinematics;
pub mod loops;
pub mod redundancy;
pub mod regressor;
pub mod rnea;
pub mod symbols;
pub mod tasks;

use crate::sym::Arena;
use model_spec::Linkage;

/// Planar mechanisms with up to this many joints are derived in expanded form: M entries
/// multiplied out into sines and cosines of relative angles, which reads like the paper and,
/// for short chains, costs fewer operations (a 4-link chain's M: 57 against 174 factored).
/// Longer chains stay factored (as every spatial mechanism does), and their M comes from the
/// composite-rigid-body pass of [`crba`]: expansion grows as n⁵ (16 links took 5.5 s to derive)
/// and stops paying beyond about 8 links (8 links: C 3412 operations expanded, 2549 factored),
/// and the composite pass beats the factored Jacobian form beyond it (20 links: M 7074
/// operations against 12110) but not below (the UR5's M: 1598 against 1169).
pub const EXPANDED_UP_TO: usize = 8;

pub use closure::ClosureModel;
pub use dyad::{Dyad, DyadShape};
pub use dynamics::TreeDynamics;
pub use kinematics::TreeKinematics;
pub use loops::{LoopError, LoopSolve};
pub use regressor::{StandardKind, StandardParameter, TreeRegressor};
pub use symbols::{CoordinateSymbols, ParameterSymbol};
pub use tasks::{IkChain, TaskModel};

/// The symbolic model of one linkage.
#[derive(Debug, Clone)]
pub struct Model {
    pub arena: Arena,
    pub linkage: Linkage,
    pub parameters: Vec<ParameterSymbol>,
    /// Coordinates in model order: actuated first.
    pub coordinates: Vec<CoordinateSymbols>,
    pub tree: TreeKinematics,
    pub dynamics: TreeDynamics,
    pub closures: ClosureModel,
    /// Passive-coordinate solve, in order.
    pub loops: Vec<LoopSolve>,
    pub tasks: Vec<TaskModel>,
    /// The generalized forces linear in the standard inertial and drive parameters.
    pub regressor: TreeRegressor,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MechanicsError {
    #[error("spec `{spec}`: {source}")]
    Loops { spec: String, source: LoopError },
    /// `at`: the spec file, line and column of the first closure (`file:line:col`).
    #[error("{at}: spec `{spec}`: {source}")]
    Redundancy {
        spec: String,
        at: String,
        /// Boxed: the error is rare and large, and `Result<Model, _>` is everywhere.
        source: Box<redundancy::RedundancyError>,
    },
}

/// `file:line:col` of the first closure's declaration (the spec's file when unknown).
fn closure_location(linkage: &Linkage) -> String {
    let span = linkage
        .closures
        .first()
        .and_then(|c| linkage.name_span(model_spec::NameKind::Closure, &c.name))
        .unwrap_or(0..0);
    let located = model_spec::located_in(
        linkage.sources(),
        vec![model_spec::Located::new(span, String::new(), "")],
    );
    located.items.first().map_or_else(
        || linkage.source.clone(),
        |d| format!("{}:{}:{}", d.file, d.line, d.col),
    )
}

impl Model {
    /// Derives the whole model.
    pub fn derive(linkage: &Linkage) -> Result<Model, MechanicsError> {
        let mut arena = Arena::new();
        arena.keep_factored =
            linkage.kind == model_spec::Kind::Spatial || linkage.joints.len() > EXPANDED_UP_TO;
        let (parameters, coordinates) = symbols::declare(&mut arena, linkage);
        let tree = kinematics::tree(&mut arena, linkage, &coordinates);
        let dynamics = dynamics::derive(&mut arena, linkage, &coordinates, &tree);
        let closures = closure::derive(&mut arena, linkage, &parameters, &coordinates, &tree)
            .map_err(|source| MechanicsError::Redundancy {
                spec: linkage.name.clone(),
                at: closure_location(linkage),
                source: Box::new(source),
            })?;
        let loops =
            loops::plan(&mut arena, linkage, &coordinates, &tree, &closures).map_err(|source| {
                MechanicsError::Loops {
                    spec: linkage.name.clone(),
                    source,
                }
            })?;
        let tasks = tasks::derive(&mut arena, linkage, &coordinates, &tree);
        let regressor = regressor::derive(
            &mut arena,
            linkage,
            &coordinates,
            &tree,
            &dynamics.drive_inertia,
        );
        Ok(Model {
            arena,
            linkage: linkage.clone(),
            parameters,
            coordinates,
            tree,
            dynamics,
            closures,
            loops,
            tasks,
            regressor,
        })
    }

    /// Number of tree coordinates.
    pub fn n(&self) -> usize {
        self.coordinates.len()
    }

    /// Number of actuated coordinates.
    pub fn na(&self) -> usize {
        self.coordinates.iter().filter(|c| c.actuated).count()
    }

    /// Number of closure equations.
    pub fn nc(&self) -> usize {
        self.closures.residual.len()
    }
}
