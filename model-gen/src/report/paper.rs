//! The comparison with the paper (`000_2e8b1157081d757a`, the five-bar knee device) for the
//! specs of that device, item by item from `errata.md`: what the paper prints (transcribed,
//! the only hand-typed formulas of a report), what the derivation gives (printed by the engine
//! from the model), and why they differ.

use super::content::{HalfAnglePart, Quantity, Report, Side};
use super::document::{Block, Builder, Section, fmt_num};
use super::notation::text_in_math;

/// The specs of the paper's device: coordinates Q1..Q4 with the foot loop first.
pub fn is_paper_device(report: &Report) -> bool {
    super::points::is_paper_model(&report.model)
}

/// One item: a heading, the paper's equations, the derived ones, and the explanation.
struct Item {
    title: String,
    paper: Vec<String>,
    derived: Vec<String>,
    why: String,
}

fn push(b: &Builder, blocks: &mut Vec<Block>, item: Item) {
    blocks.push(b.text(&format!("**{}**", item.title)));
    if !item.paper.is_empty() {
        blocks.push(b.text("The paper prints:"));
        blocks.push(Block::Equations(item.paper));
    }
    if !item.derived.is_empty() {
        blocks.push(b.text("The derivation gives:"));
        blocks.push(Block::Equations(item.derived));
    }
    blocks.push(b.text(&item.why));
}

/// `lhs = formula`, or nothing.
fn f(b: &Builder, lhs: &str, q: Quantity) -> Vec<String> {
    b.eq_of(lhs, q).into_iter().collect()
}

fn paper_eq(b: &Builder, tex: &str, tag: &str) -> String {
    // The paper's equations are whole equations (`lhs = rhs`): split at the first `=`.
    match tex.split_once(" = ") {
        Some((l, r)) => b.eq_tagged(l, r, Some(tag)),
        None => b.eq_tagged(tex, "", Some(tag)),
    }
}

/// The comparison section.
pub fn comparison(b: &Builder) -> Section {
    let report = b.report();
    let leg = report.model.linkage.name == "knee_5bar_leg";
    let mut blocks = vec![b.text(
        "Item by item from `errata.md` (the project's list of known disagreements): the paper's printed equation (transcribed from its text, the only hand-typed formulas of this report), the equation the derivation gives (printed by the engine from the model, as everywhere above), and why. Where they differ, the derivation is what the generated code computes.",
    )];
    let q = |i: usize| b.coordinate(i);
    // Eqs. 4-5.
    let mut derived = Vec::new();
    for r in 0..2 {
        derived.extend(f(
            b,
            &format!("\\Phi_{{{}}}", r + 1),
            Quantity::ClosureResidual { row: r },
        ));
    }
    push(b, &mut blocks, Item {
        title: "Eqs. 4-5, loop closure.".into(),
        paper: vec![
            paper_eq(b, "L_1 C_1 + L_3 C_{13} - L_5 - L_2 C_2 - L_4 C_{24} = 0", "Eq. 4"),
            paper_eq(b, "L_1 S_1 + L_3 S_{13} - L_2 S_2 - L_4 S_{24} = 0", "Eq. 5"),
        ],
        derived,
        why: "Agree: $\\Phi = p_a - p_b$ for the cut joint `foot` (tip of link 3 minus tip of link 4), with $Q_3$, $Q_4$ relative to links 1 and 2 as in the paper.".into(),
    });
    // Eqs. 7-8.
    let foot = text_in_math("foot", b.target);
    let mut derived = f(
        b,
        &format!("X_{{{foot}}}"),
        Quantity::TaskPosition { task: 0, axis: 0 },
    );
    derived.extend(f(
        b,
        &format!("Y_{{{foot}}}"),
        Quantity::TaskPosition { task: 0, axis: 1 },
    ));
    for axis in 0..2 {
        derived.extend(f(
            b,
            &b.closure_point(0, Side::B, Some(axis)),
            Quantity::ClosurePoint {
                closure: 0,
                side: Side::B,
                axis,
            },
        ));
    }
    push(b, &mut blocks, Item {
        title: "Eqs. 7-8, the foot through each open chain.".into(),
        paper: vec![
            paper_eq(b, "X_e = L_1 C_1 + L_3 C_{13}", "Eq. 7"),
            paper_eq(b, "Y_e = L_1 S_1 + L_3 S_{13}", "Eq. 7"),
            paper_eq(b, "X_e = L_5 + L_2 C_2 + L_4 C_{24}", "Eq. 8"),
            paper_eq(b, "Y_e = L_2 S_2 + L_4 S_{24}", "Eq. 8"),
        ],
        derived,
        why: "Agree: the task point `foot` (tip of link 3) and the other end of the cut joint (tip of link 4).".into(),
    });
    // Eq. 9.
    let mut derived = Vec::new();
    for (chain, u) in [(0usize, 0usize), (1, 1)] {
        if let Some(e) = b.half_angle_eq(0, chain, &q(u)) {
            derived.push(e);
        }
    }
    for (chain, u) in [(0usize, 2usize), (1, 3)] {
        derived.extend(f(
            b,
            &q(u),
            Quantity::IkAngle {
                task: 0,
                chain,
                unknown: 1,
            },
        ));
    }
    // The paper's signs (+α, +γ in the proximal angles, −2 tan⁻¹ in the distal ones) select
    // sin Q3 < 0 and sin Q4 < 0 (errata 11); the spec's working mode of each chain is the sign
    // of the sine of its distal angle.
    let chains = report.ik.first().and_then(|c| c.as_ref());
    let modes: Vec<String> = chains
        .map(|chains| {
            chains
                .iter()
                .take(2)
                .enumerate()
                .map(|(c, chain)| {
                    let distal = q(chain.unknowns[1]);
                    let negative = chain.mode == model_spec::AssemblyMode::Negative;
                    format!(
                        "chain {} (through `{}`) is {} ($\\sin {distal} {} 0$, $\\sigma = {}$): {}",
                        c + 1,
                        chain.body,
                        super::document::mode_word(chain.mode),
                        if negative { "<" } else { ">" },
                        if chain.sign > 0.0 { "+1" } else { "-1" },
                        if negative {
                            "the paper's choice"
                        } else {
                            "the opposite of the paper's, whose sign of the root and of the distal angle would put the elbow on the other side"
                        }
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let half = |p| {
        report
            .expr(Quantity::HalfAngle {
                task: 0,
                chain: 0,
                part: p,
            })
            .is_some()
    };
    push(
        b,
        &mut blocks,
        Item {
            title: "Eq. 9, inverse kinematics (errata 5 and 11).".into(),
            paper: vec![
                paper_eq(
                    b,
                    "Q_1 = 2 \\tan^{-1} \\left(\\frac{2L_1 Y_e + \\alpha}{L_1^2 + 2L_1 X_e - L_3^2 + X_e^2 + Y_e^2} \\right)",
                    "Eq. 9",
                ),
                paper_eq(
                    b,
                    "Q_2 = 2 \\tan^{-1} \\left(\\frac{2L_2 Y_e + \\gamma}{L_2^2 + 2L_2 P_a - L_4^2 + P_a^2 + Y_e^2} \\right)",
                    "Eq. 9",
                ),
                paper_eq(
                    b,
                    "Q_3 = -2 \\tan^{-1} \\left(\\frac{\\alpha\\sqrt{\\beta}}{\\beta} \\right), \\quad Q_4 = -2 \\tan^{-1} \\left(\\frac{\\gamma\\sqrt{\\delta}}{\\delta} \\right)",
                    "Eq. 9",
                ),
                paper_eq(
                    b,
                    "\\alpha = \\sqrt{\\beta(L_1^2 + 2L_1L_3) + L_3^2 - X_e^2 - Y_e^2}, \\quad \\beta = -L_1^2 + 2L_1L_3 - L_3^2 + X_e^2 + Y_e^2",
                    "Eq. 9",
                ),
                paper_eq(
                    b,
                    "\\gamma = \\sqrt{\\delta(L_2^2 + 2L_2L_4) + L_4^2 - P_a^2 - Y_e^2}, \\quad \\delta = -L_2^2 + 2L_2L_4 - L_4^2 + P_a^2 + Y_e^2, \\quad P_a = X_e - L_5",
                    "Eq. 9",
                ),
            ],
            derived,
            why: format!(
                "The paper's $\\alpha$ closes a parenthesis too early: $\\beta (L_1^2 + 2 L_1 L_3) + L_3^2 - X_e^2 - Y_e^2$ adds a fourth power of length to squares. With $\\beta = X_e^2 + Y_e^2 - (L_1 - L_3)^2$, the radicand is $\\beta ((L_1 + L_3)^2 - X_e^2 - Y_e^2)$, which is $\\Delta_1$ above (likewise $\\gamma^2 = \\Delta_2$ with $P_a = X_e - L_5$). The sign in front of the root is the working mode, which the paper leaves implicit: its $+\\alpha$, $+\\gamma$ and $-2 \\tan^{{-1}}$ select $\\sin Q_3 < 0$ and $\\sin Q_4 < 0$. In this spec {}. {}The paper's distal form $-2 \\tan^{{-1}}(\\alpha \\sqrt{{\\beta}} / \\beta) = -2 \\tan^{{-1}}(\\alpha / \\sqrt{{\\beta}})$ is wrong even with $\\alpha$ corrected, not merely short of the quadrant: $\\alpha / \\sqrt{{\\beta}}$ is a length, not a tangent. The consistent half-angle form is $\\tan(Q_3 / 2) = \\mp \\alpha / \\beta = \\mp \\sqrt{{((L_1 + L_3)^2 - X_e^2 - Y_e^2) / (X_e^2 + Y_e^2 - (L_1 - L_3)^2)}}$ (the upper sign for the paper's branch). The printed form is off by 2e-3 to 1.2 rad over the device's range (errata 11); within the joint limits the test `report_paper` finds it off by 2.7e-3 to 0.64 rad. The derivation computes the distal angles from the elbows $B_1$, $B_2$ of the circle intersections (the task-point section) instead; the test `report_paper` checks the consistent form against them.",
                modes.join("; "),
                if half(HalfAnglePart::Numerator) {
                    "The half-angle form is printed from the same chains as the generated inverse kinematics and evaluated against it by the tests. "
                } else {
                    ""
                }
            ),
        },
    );
    // Centroids.
    let mut derived = Vec::new();
    for body in 0..4 {
        derived.extend(f(
            b,
            &format!("X_{{{}}}", body + 1),
            Quantity::ComPosition { body, axis: 0 },
        ));
        derived.extend(f(
            b,
            &format!("Y_{{{}}}", body + 1),
            Quantity::ComPosition { body, axis: 1 },
        ));
    }
    for body in 0..4 {
        derived.extend(f(
            b,
            &format!("\\dot X_{{{}}}", body + 1),
            Quantity::ComVelocity { body, axis: 0 },
        ));
        derived.extend(f(
            b,
            &format!("\\dot Y_{{{}}}", body + 1),
            Quantity::ComVelocity { body, axis: 1 },
        ));
    }
    push(b, &mut blocks, Item {
        title: "Section 4.3, centroid positions and velocities.".into(),
        paper: vec![
            paper_eq(b, "X_1 = L_{c1} C_1, \\quad Y_1 = L_{c1} S_1, \\quad X_2 = L_{c2} C_2, \\quad Y_2 = L_{c2} S_2", "Sec. 4.3"),
            paper_eq(b, "X_3 = L_{c3} C_{13} + L_1 C_1, \\quad Y_3 = L_{c3} S_{13} + L_1 S_1", "Sec. 4.3"),
            paper_eq(b, "X_4 = L_{c4} C_{24} + L_2 C_2, \\quad Y_4 = L_{c4} S_{24} + L_2 S_2", "Sec. 4.3"),
            paper_eq(b, "\\dot X_3 = -L_{c3} S_{13} (\\dot Q_1 + \\dot Q_3) - L_1 S_1 \\dot Q_1, \\quad \\dot Y_3 = L_{c3} C_{13} (\\dot Q_1 + \\dot Q_3) + L_1 C_1 \\dot Q_1", "Sec. 4.3"),
            paper_eq(b, "\\dot X_4 = -L_{c4} S_{24} (\\dot Q_2 + \\dot Q_4) - L_2 S_2 \\dot Q_2, \\quad \\dot Y_4 = L_{c4} C_{24} (\\dot Q_2 + \\dot Q_4) + L_2 C_2 \\dot Q_2", "Sec. 4.3"),
        ],
        derived,
        why: "Links 1 and 3 agree. Links 2 and 4 do not: the paper's $X_2 = L_{c2} C_2$ and $X_4 = L_{c4} C_{24} + L_2 C_2$ measure from $A_2$, while its own Eqs. 4 and 8 put $A_2$ at $(L_5, 0)$ in the frame of $A_1$; the derivation adds $L_5$ to both. The velocities agree (the constant drops out), so $K$ is unaffected, and $V$ uses the heights $Y_i$ only, which agree: the omission is harmless for the dynamics but is not agreement. The paper says the centroids are assumed at mid-link; the spec uses Table 3's $L_{ci}$, which are half the lengths to within 0.3 mm.".into(),
    });
    // Eq. 10.
    let mut derived = Vec::new();
    for body in 0..4 {
        derived.extend(f(
            b,
            &format!("\\omega_{{{}}}", body + 1),
            Quantity::AngularVelocity { body },
        ));
    }
    derived.extend(f(b, "K", Quantity::KineticEnergy));
    push(
        b,
        &mut blocks,
        Item {
            title: "Eq. 10, kinetic energy (errata 1).".into(),
            paper: vec![paper_eq(
                b,
                "K = \\frac{1}{2} \\sum_{i=1}^4 [I_i \\dot Q_i + m_i (\\dot X_i + \\dot Y_i)]",
                "Eq. 10",
            )],
            derived,
            why: format!(
                "Kinetic energy is quadratic in the velocities, $K = \\frac{{1}}{{2}} \\sum_i [J_i \\omega_i^2 + m_i (\\dot X_i^2 + \\dot Y_i^2)]$, and the rotational term needs each link's absolute angular velocity: $Q_3$, $Q_4$ are relative angles, so $\\omega_3 = \\dot Q_1 + \\dot Q_3$ and $\\omega_4 = \\dot Q_2 + \\dot Q_4$, not $\\dot Q_3$, $\\dot Q_4$. The paper's $I_i$ is the spec's $J_i$ (about the centroid).{}",
                if leg {
                    " Here $K$ also contains the patient's thigh and shank."
                } else {
                    ""
                }
            ),
        },
    );
    // Eq. 11.
    push(b, &mut blocks, Item {
        title: "Eq. 11, potential energy (errata 2).".into(),
        paper: vec![paper_eq(b, "P = \\frac{1}{2} \\sum_{i=1}^4 m_i g Y_i", "Eq. 11")],
        derived: f(b, "V", Quantity::PotentialEnergy),
        why: "The potential energy of a mass $m$ at height $Y$ is $m g Y$: there is no factor 1/2.".into(),
    });
    // dP.
    let mut derived = f(
        b,
        &format!("G_{{1}} = \\partial V / \\partial {}", q(0)),
        Quantity::Gravity { row: 0 },
    );
    derived.extend(f(
        b,
        &format!("G_{{2}} = \\partial V / \\partial {}", q(1)),
        Quantity::Gravity { row: 1 },
    ));
    push(b, &mut blocks, Item {
        title: "dP1 and dP2, the gravity torques (errata 3).".into(),
        paper: vec![
            paper_eq(b, "dP_1 = g M_1 L_{c1} C_1 + M_3 L_{c3} C_{13} Q_1 + L_1 C_1", "Sec. 5.1"),
            paper_eq(b, "dP_2 = g (M_1 L_{c2} C_2 + M_4 L_{c4} C_{24} Q_2 + L_2 C_2)", "Sec. 5.1"),
        ],
        derived,
        why: "The printed parentheses are garbled (a stray factor $Q_i$, $L_1 C_1$ outside the mass term), and $dP_2$ uses $M_1$ for link 2. These are the derivatives of $V$ in tree coordinates, before the loop closure is applied; the reduced gravity torques are $G_r = S^T G$ (reduced dynamics).".into(),
    });
    // dK.
    let mut derived = Vec::new();
    for i in 0..2 {
        derived.extend(f(
            b,
            &format!("\\partial K / \\partial {}", q(i)),
            Quantity::KineticEnergyPartial { coordinate: i },
        ));
    }
    for i in 0..2 {
        derived.extend(f(
            b,
            &format!("(C \\dot q)_{{{}}}", i + 1),
            Quantity::CoriolisForce { row: i },
        ));
    }
    push(b, &mut blocks, Item {
        title: "dK1 and dK2, the velocity terms.".into(),
        paper: vec![
            paper_eq(b, "dK_1 = L_1 L_{c4} M_3 \\dot Q_1 \\dot Q_4 S_{2-14} - L_{c3} L_{c4} M_4 \\dot Q_2 \\dot Q_3 S_\\phi - L_{c3} L_{c4} \\dot Q_3 \\dot Q_4 S_\\phi (M_3 + M_4) - L_{c3} L_{c4} M_3 \\dot Q_1 \\dot Q_4 S_\\phi - L_2 L_{c3} M_4 \\dot Q_2 \\dot Q_3 S_{13-4}", "Sec. 5.1"),
            paper_eq(b, "dK_2 = L_{c3} L_{c4} M_3 \\dot Q_1 \\dot Q_4 S_\\phi - L_2 L_{c4} M_4 \\dot Q_2^2 S_2 + L_{c3} L_{c4} M_4 \\dot Q_3 S_\\phi (M_4 \\dot Q_2 + M_3 \\dot Q_4) + L_{c3} L_{c4} M_4 \\dot Q_3 \\dot Q_4 S_\\phi - L_1 L_{c4} M_3 \\dot Q_1 \\dot Q_4 S_{2-14} - L_2 L_{c4} M_4 \\dot Q_2 \\dot Q_4 S_2", "Sec. 5.1"),
        ],
        derived,
        why: "The paper defines $dK_i = \\partial K / \\partial Q_i$, but its own $K$ (Eq. 10 corrected) depends on $Q_3$ and $Q_4$ only, through $C_3$ and $C_4$ in $M$: the derivatives with respect to the actuated $Q_1$, $Q_2$ vanish, and terms in $S_{2-14}$ or in the undefined $S_\\phi$ (and $M_4^2$ in $dK_2$) cannot arise from it. The velocity terms of the actuated rows are $(C \\dot q)_1$, $(C \\dot q)_2$ above; the passive rows are not dropped but eliminated by the projection $S^T$ (next item). Not in `errata.md`: noted here because the printed terms cannot be reproduced.".into(),
    });
    // Eqs. 13-14.
    let mut derived = Vec::new();
    for (i, j) in [(0usize, 2usize), (1, 3)] {
        derived.extend(f(
            b,
            &format!("M_{{{}}}", b.ij(i, j)),
            Quantity::MassMatrix { row: i, col: j },
        ));
    }
    derived.push(b.eq(
        "\\tau",
        "M_{r}(q) \\ddot q_{a} + h_{r}(q, \\dot q_{a}), \\qquad M_{r} = S^{T} M S",
    ));
    let mut why = "The reduced model has a full $2 \\times 2$ inertia matrix in the actuated coordinates, configuration-dependent through $S$, plus velocity and gravity terms: the passive links couple the two actuators. The scalar $I_i \\ddot Q_i$ per actuator drops that coupling (and the tree entries $M_{13}$, $M_{24}$ above). The second formulation (Sec. 5.2) writes a matrix $D$, the paper's generalised inertia matrix, which is the right structure ($D$ plays the part of $M_r$) but is not given. The number (13) labels three equations: Eq. 13 itself and both equations of the second formulation, all printed above; Eq. 14 is used once.".to_string();
    if let Ok(pose) = &b.pose {
        let na = report.model.na();
        if let Ok(r) = b.eval.reduced(pose, &vec![0.0; na]) {
            let mean = (r.mass[0][0] * r.mass[1][1]).sqrt();
            why.push_str(&format!(
                " At the reference pose, $M_r$ = [[{}, {}], [{}, {}]] kg m^2: the off-diagonal entry {} kg m^2 is {} times the geometric mean {} kg m^2 of the diagonal entries.",
                fmt_num(r.mass[0][0]),
                fmt_num(r.mass[0][1]),
                fmt_num(r.mass[1][0]),
                fmt_num(r.mass[1][1]),
                fmt_num(r.mass[0][1]),
                fmt_num(r.mass[0][1] / mean),
                fmt_num(mean)
            ));
        }
    }
    push(
        b,
        &mut blocks,
        Item {
            title: "Eqs. 13-14, equations of motion (errata 4).".into(),
            paper: vec![
                paper_eq(b, "I_1 \\ddot Q_1 - dK_1 + dP_1 = \\tau_1", "Eq. 13"),
                paper_eq(b, "I_2 \\ddot Q_2 - dK_2 + dP_2 = \\tau_2", "Eq. 14"),
                paper_eq(
                    b,
                    "D \\ddot Q_1 + \\dot D \\dot Q_1 - dK_1 + G_1 = \\tau_1",
                    "Sec. 5.2, numbered 13",
                ),
                paper_eq(
                    b,
                    "D \\ddot Q_2 + \\dot D \\dot Q_2 - dK_2 + G_2 = \\tau_2",
                    "Sec. 5.2, numbered 13",
                ),
            ],
            derived,
            why,
        },
    );
    // L5 and the inertias.
    let l = &report.model.linkage;
    let l5 = l.parameter("L5");
    push(
        b,
        &mut blocks,
        Item {
            title: "Table 3, the ground link L5 (errata 6).".into(),
            paper: vec![],
            derived: vec![],
            why: format!(
                "Table 3 gives no $L_5$. The spec sets $L_5$ = {} m: {}",
                fmt_num(b.value("L5")),
                l5.map(|p| p.doc.clone()).unwrap_or_default()
            ),
        },
    );
    let rows: Vec<Vec<String>> = (1..=4)
        .map(|i| {
            let (j, m, len) = (
                b.value(&format!("J{i}")),
                b.value(&format!("m{i}")),
                b.value(&format!("L{i}")),
            );
            vec![
                format!("{i}"),
                fmt_num(j),
                fmt_num(m * len * len / 12.0),
                fmt_num(m * len * len / 3.0),
            ]
        })
        .collect();
    blocks.push(b.text("**Table 3, the link inertias (errata 6).**"));
    blocks.push(b.table(
        &[
            "Link",
            "$J_i$ (Table 3, kg m^2)",
            "$m_i L_i^2 / 12$",
            "$m_i L_i^2 / 3$",
        ],
        "lrrr",
        rows,
    ));
    blocks.push(b.text("The $J_i$ of Table 3 are neither a uniform bar's inertia about its centroid nor about its end (the links carry motors, bearings and clamps): the spec takes them as given, about the centroid."));
    if leg {
        let mut derived = f(b, &b.param("L6"), quantity_of_parameter(report, "L6"));
        for axis in 0..2 {
            derived.extend(f(
                b,
                &b.closure_point(1, Side::A, Some(axis)),
                Quantity::ClosurePoint {
                    closure: 1,
                    side: Side::A,
                    axis,
                },
            ));
        }
        push(b, &mut blocks, Item {
            title: "Eqs. 3 and 6, the patient's leg.".into(),
            paper: vec![
                paper_eq(b, "L_6 = x + L_{thigh} + L_{leg}", "Eq. 3"),
                paper_eq(b, "X_e = L_{thigh} C_{\\rho_1} + L_{leg} C_{\\rho_1 \\rho_2} + L_6", "Eq. 6"),
                paper_eq(b, "Y_e = L_{thigh} S_{\\rho_1} + L_{leg} S_{\\rho_1 \\rho_2}", "Eq. 6"),
            ],
            derived,
            why: "Agree, with the heel (point a of the cut joint `heel`) at the hip $(L_6, y_{hip})$ plus the thigh and shank: the paper puts the hip at the height of the actuator axes, the spec at `hip_y` below them (the table height chosen by the geometry analysis; with `hip_y` = 0 the two coincide).".into(),
        });
        let shank = l.parameter("shank_length").map(|p| match p.kind {
            model_spec::ParamKind::Runtime { default, min, max } => {
                format!("default {default} m, range [{min}, {max}] m")
            }
            _ => String::new(),
        });
        push(
            b,
            &mut blocks,
            Item {
                title: "Section 6.1 and Table 2, the patient's segments (errata 8 and 9).".into(),
                paper: vec![],
                derived: vec![],
                why: format!(
                    "The paper simulates $L_{{thigh}}$ = 0.42 m and $L_{{leg}}$ = 0.32 m for a patient 1.70 m tall, below Table 2's own leg range (0.342-0.465 m). The spec's segment lengths are runtime parameters with defaults from an anthropometric table and ranges that include the paper's case (`shank_length`: {}). Erratum 9: Table 2's \"thigh width 0.473-0.639 m\" and \"leg width 0.30-0.408 m\" are perimeters, not widths (0.47-0.64 m across would be no thigh's width; Figure 1 names them $L_{{utp}}$, the upper thigh perimeter, and $L_{{ml}}$, the middle leg perimeter). They size the device's cuffs, not the dynamics: the spec uses neither, taking the segments' masses and inertias from the anthropometric table.",
                    shank.unwrap_or_default()
                ),
            },
        );
    } else {
        blocks.push(b.text("**Eqs. 1-2, Section 6.1 and Table 2, the patient (errata 7 to 9).**"));
        blocks.push(b.text("Erratum 7: Eq. 2, $M_l = 0.0226 M_b + L_{pf} L_{ml}^2 - 0.016$, lacks the coefficient of its volume term (Eq. 1 has 12.76) and adds cubic metres to kilograms. Erratum 8: Section 6.1's $L_{leg}$ = 0.32 m is below Table 2's own range for the leg (0.342-0.465 m). Erratum 9: Table 2's \"thigh width 0.473-0.639 m\" and \"leg width 0.30-0.408 m\" are perimeters, not widths (Figure 1 names them $L_{utp}$, the upper thigh perimeter, and $L_{ml}$, the middle leg perimeter): they size the cuffs, not the dynamics. This spec has no patient: `knee_5bar_leg` takes the segment lengths, masses and inertias as runtime parameters with defaults from a standard anthropometric table, and uses neither perimeter."));
    }
    // The transition.
    let mut derived = f(b, "p_{1}", Quantity::ParallelMeasure { step: 0 });
    if let Some(v) = b.at_pose(Quantity::ParallelMeasure { step: 0 }) {
        derived.push(b.eq("p_{1}(q_{\\text{ref}})", &fmt_num(v)));
    }
    push(
        b,
        &mut blocks,
        Item {
            title: "Section 6.1, the \"transition\" (errata 10).".into(),
            paper: vec![],
            derived,
            why: format!(
                "The paper's transition, where $L_3$ and $L_4$ are parallel and \"the torque needed is very high\", is the parallel (type II) singularity of the loop: the normalised determinant $p_1$ of $\\partial \\Phi / \\partial (Q_3, Q_4)$ above vanishes when the two distal links are aligned ($B_1$, $E$ and $B_2$ on one line), and the constraint forces grow without bound. Its sign is the assembly mode. The joint limits do not keep the device away from it: at $Q$ = ({}), inside all four limits, $L_3$ and $L_4$ are collinear ($p_1 \\approx 10^{{-16}}$), and both assembly modes occur within the limits (the test `report_paper` checks both). What keeps the device away from it is the runtime: the safety supervisor (`runtime/src/safety`) latches a protective stop when the device's singularity margin, the smallest of $|\\sin Q_3|$, $|\\sin Q_4|$ and $p_1$ taken with the sign of the spec's assembly mode, falls below `min_device_margin` ({} by default), and the set-up (`runtime/src/setup.rs`) places each patient so that both routines keep a margin of at least {} (`DESIGN_MARGIN`).",
                TRANSITION_EXAMPLE_DEG
                    .map(|d| format!("{d} deg"))
                    .join(", "),
                MIN_DEVICE_MARGIN,
                DESIGN_MARGIN
            ),
        },
    );
    Section {
        title: "Comparison with the paper".into(),
        blocks,
    }
}

/// A configuration inside the device's joint limits where L3 and L4 are collinear (Q1..Q4 in
/// degrees, rounded to 0.01 deg); `tests/report_paper.rs` solves for the exact one next to it.
pub const TRANSITION_EXAMPLE_DEG: [f64; 4] = [75.0, -6.04, -117.17, 143.87];

/// The runtime's margins the comparison quotes (`runtime/src/safety/mod.rs`,
/// `runtime/src/setup.rs`); `tests/report_paper.rs` checks that the runtime still uses them.
pub const MIN_DEVICE_MARGIN: f64 = 0.15;
pub const DESIGN_MARGIN: f64 = 0.3;

fn quantity_of_parameter(report: &Report, name: &str) -> Quantity {
    let i = report
        .model
        .parameters
        .iter()
        .position(|p| p.name == name)
        .unwrap_or(usize::MAX);
    Quantity::ParameterDefinition { parameter: i }
}
