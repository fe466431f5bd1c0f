//! The identification items of a module: `NB`, `BASE_PARAMETERS` (the names of
//! [`crate::identify`]'s base parameters, as string literals: spec names never become
//! identifiers here), `base_parameter_values(p)` (the standard-to-base map, folded like every
//! other expression of the spec's parameters) and `regressor(p, q, qd_a, qdd_a)`, the base
//! columns of the tree regressor projected through the closures, Y_b = Sᵀ Y_tree(q, S q̇_a,
//! S q̈_a + Ṡq̇_a), as one fused straight-line body with the same loop-block checks as
//! `inverse_dynamics`, so that `regressor · base_parameter_values = inverse_dynamics`.
//!
//! A spec on the numeric projection path (no closed-form reduction) has no `regressor`, as it
//! has no `_at` twins: the two constants and `base_parameter_values` are still emitted.

use super::{Emitter, Input, Layout, doc, usize_lit};
use crate::emit::fused::Reduction;
use crate::identify::BaseParameters;
use crate::sym::ExprId;
use proc_macro2::{Literal, TokenStream};
use quote::quote;
use std::collections::{BTreeSet, HashMap, HashSet};

impl Emitter<'_> {
    /// `NB`, `BASE_PARAMETERS`, `base_parameter_values` and, with a closed-form reduction,
    /// `regressor`.
    pub(super) fn identification_items(
        &mut self,
        base: &BaseParameters,
        reduction: Option<&Reduction>,
    ) -> Result<TokenStream, super::EmitError> {
        let nb = base.parameters.len();
        let nb_l = usize_lit(nb);
        let names: Vec<Literal> = base
            .parameters
            .iter()
            .map(|b| Literal::string(&b.name))
            .collect();
        let mut items = vec![quote! {
            /// Number of base parameters: the columns of [`regressor`].
            pub const NB: usize = #nb_l;
            /// The base parameters, in the regressor's column order: each a standard parameter
            /// (`m_<body>`, `mx_<body>` = m·c_x, `izz_<body>` about the body frame's origin,
            /// `ia_<coordinate>` a drive's inertia, `fv_`/`fc_` its viscous and Coulomb friction)
            /// plus what regroups into it (see [`base_parameter_values`]).
            pub const BASE_PARAMETERS: [&str; NB] = [#(#names),*];
        }];
        items.push(self.base_values_fn(base)?);
        if let Some(r) = reduction {
            items.push(self.regressor_fn(base, r)?);
        }
        Ok(quote!(#(#items)*))
    }

    fn base_values_fn(&mut self, base: &BaseParameters) -> Result<TokenStream, super::EmitError> {
        let m = self.model;
        self.begin_function();
        let values: Vec<ExprId> = (0..base.parameters.len())
            .map(|j| {
                let v = base.value(m, &mut self.low.arena, j);
                self.low.lower(v)
            })
            .collect();
        let mut have = BTreeSet::new();
        let b = self.block(&values, &mut have, "base_parameter_values")?;
        let outs = b.outputs;
        let stmts = b.stmts;
        let body = quote!(#(#stmts)* [#(#outs),*]);
        let mut used = HashSet::new();
        super::idents_in(&body, &mut used);
        let p_arg = Self::params_arg(&used);
        self.end_function();
        let definitions: Vec<String> = base
            .parameters
            .iter()
            .map(|b| format!("- `{}` = {}", b.name, b.definition))
            .collect();
        let docs = doc(&format!(
            "The base parameters' values under `p`, in the order of [`BASE_PARAMETERS`]: the map\nfrom the standard parameters (each body's m, m·c and inertia about its frame's origin,\neach drive's inertia and friction) to the base ones:\n\n{}",
            definitions.join("\n")
        ));
        let cost = self.cost_doc("base_parameter_values");
        Ok(quote! {
            #docs
            #cost
            pub fn base_parameter_values(#p_arg) -> [Real; NB] {
                #body
            }
        })
    }

    fn regressor_fn(
        &mut self,
        base: &BaseParameters,
        r: &Reduction,
    ) -> Result<TokenStream, super::EmitError> {
        let m = self.model;
        let na = m.na();
        let qdd_a: Vec<ExprId> = m.coordinates[..na]
            .iter()
            .map(|c| self.low.arena.sym(c.qdd))
            .collect();
        let qdd = r.accelerations(&mut self.low.arena, &qdd_a);
        // q̈ of every coordinate → S q̈_a + Ṡq̇_a (in q, q̇_a and q̈_a only), then the passive
        // velocities → S q̇_a.
        let mut accelerations = HashMap::new();
        for (c, e) in m.coordinates.iter().zip(&qdd) {
            let s = self.low.arena.sym(c.qdd);
            accelerations.insert(s, *e);
        }
        let mut columns = Vec::new();
        for k in base.columns() {
            let tree: Vec<ExprId> = m.regressor.columns[k]
                .iter()
                .map(|e| {
                    let l = self.low.lower(*e);
                    let a = &mut self.low.arena;
                    let l = a.substitute(l, &accelerations);
                    r.at_velocity(a, l)
                })
                .collect();
            columns.push(r.project(&mut self.low.arena, &tree));
        }
        // Row-major NA × NB.
        let outputs: Vec<ExprId> = (0..na)
            .flat_map(|i| columns.iter().map(move |c| c[i]))
            .collect();
        let nb = base.parameters.len();
        self.fused_variant(
            "regressor",
            doc(
                "The base regressor Y_b (NA × NB): τ = Y_b · [`base_parameter_values`]`(p)` =\n[`inverse_dynamics`], the forces linear in the base parameters, for identification\n(Y_b = Sᵀ Y(q, q̇, q̈) with q̇ = S q̇_a, q̈ = S q̈_a + Ṡq̇_a; the columns of\n[`BASE_PARAMETERS`]).",
            ),
            &[Input::Q, Input::QdA, Input::QddA],
            &r.pivots.clone(),
            outputs,
            quote!([[Real; NB]; NA]),
            Layout::Matrix(nb),
            false,
        )
    }
}
