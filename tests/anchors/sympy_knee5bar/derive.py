#!/usr/bin/env python3
"""The SymPy anchor for knee_5bar inverse dynamics: what a user would write instead of model-gen.

Reads the spec (model-spec/specs/knee_5bar.toml, the source of truth: parameters, bodies,
joints, closures, gravity), builds the planar kinematics from its joints, forms Lagrange's
equations with sympy.physics.mechanics.LagrangesMethod with the closure Phi = p_a - p_b as
holonomic constraints, reduces them to the actuated coordinates and writes C through
`sympy.cse` + `sympy.ccode`:

    E(q, qd, qdd) = M qdd - f            (LagrangesMethod: mass_matrix[:, :n], forcing;
                                          E = M qdd + C qd + G, the lambda columns dropped)
    Phi_q         = -lam_coeffs          (LagrangesMethod's multiplier coefficients)
    qd_p  = -Phi_p^-1 Phi_a qd_a
    qdd_p = -Phi_p^-1 (Phi_a qdd_a + d/dt(Phi_q) qd)
    tau_a = E_a + (-Phi_p^-1 Phi_a)^T E_p = S^T E      (S = [I; -Phi_p^-1 Phi_a]; S^T Phi_q^T = 0
                                                        removes lambda)

with every parameter replaced by its numeric value. Nothing is simplified beyond SymPy's
automatic evaluation (no trigsimp): `cse` is the optimiser, as in the usual workflow.

Writes sympy_knee.c / sympy_knee.h next to this file (or in --out) and prints the op count of
the cse'd code (sympy.count_ops(visual=True) over every replacement and output expression).
"""

import argparse
import os
import sys
import time
import tomllib

import sympy as sp
from sympy.physics.mechanics import LagrangesMethod, dynamicsymbols

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))
DEFAULT_SPEC = os.path.join(ROOT, "model-spec", "specs", "knee_5bar.toml")


def load_spec(path):
    with open(path, "rb") as f:
        spec = tomllib.load(f)
    params = {name: sp.Symbol(name, positive=True) for name in spec["parameters"]}
    values = {params[name]: sp.Float(p["value"], 17) for name, p in spec["parameters"].items()}

    def ex(v):
        """A spec value: a number or an expression in the parameters."""
        if isinstance(v, (int, float)):
            return sp.Float(v, 17) if isinstance(v, float) else sp.Integer(v)
        return sp.sympify(v, locals=dict(params))

    return spec, params, values, ex


def rot(theta):
    return sp.Matrix([[sp.cos(theta), -sp.sin(theta)], [sp.sin(theta), sp.cos(theta)]])


def build_model(spec, ex):
    """Planar kinematics from the spec's joints: child frame = parent frame * T(origin) * R(q)."""
    model = spec["model"]
    if model.get("kind") != "planar":
        sys.exit(f"derive.py handles planar specs only (kind = {model.get('kind')!r})")
    joints = spec["joints"]
    actuated = [j["coordinate"] for j in joints if j.get("actuated")]
    passive = [j["coordinate"] for j in joints if not j.get("actuated")]
    order = actuated + passive  # model order: actuated first (generated COORDINATES)
    qs = dynamicsymbols(" ".join(order))
    qof = dict(zip(order, qs))
    # Frames: body -> (origin position, absolute angle), resolved from the ground outwards.
    frames = {"ground": (sp.Matrix([0, 0]), sp.Integer(0))}
    pending = list(joints)
    while pending:
        progressed = False
        for j in list(pending):
            if j["parent"] in frames:
                if j["type"] != "revolute":
                    sys.exit(f"derive.py handles revolute joints only ({j['coordinate']}: {j['type']})")
                p0, th0 = frames[j["parent"]]
                origin = sp.Matrix([ex(c) for c in j.get("origin", [0, 0])])
                frames[j["child"]] = (p0 + rot(th0) * origin, th0 + qof[j["coordinate"]])
                pending.remove(j)
                progressed = True
        if not progressed:
            sys.exit("joints do not form a tree from the ground")
    bodies = {b["name"]: b for b in spec["bodies"]}

    def point(body, local):
        p0, th = frames[body]
        return p0 + rot(th) * sp.Matrix([ex(c) for c in local])

    gvec = sp.Matrix([ex(c) for c in model["gravity"]])
    closures = []
    for c in spec.get("closures", []):
        pa = point(c["a"]["body"], bodies[c["a"]["body"]]["points"][c["a"]["point"]])
        pb = point(c["b"]["body"], bodies[c["b"]["body"]]["points"][c["b"]["point"]])
        closures.extend(list(pa - pb))  # Phi = p_a - p_b, stacked (as closure_residual)
    return order, actuated, passive, qs, frames, bodies, point, gvec, closures


def describe(order, frames, bodies, point, gvec, closures, spec):
    print("geometry read from the spec:")
    for j in spec["joints"]:
        p0, th = frames[j["child"]]
        print(f"  {j['coordinate']}: {j['parent']} -> {j['child']}, joint at {tuple(p0)}, "
              f"{j['child']} angle {th}{'  (actuated)' if j.get('actuated') else ''}")
    for name, b in bodies.items():
        print(f"  {name}: m={b['mass']} J={b['inertia']} com={b['com']} points={b.get('points', {})}")
    print(f"  gravity = {tuple(gvec)}")
    print(f"  closure Phi = p_a - p_b = {[sp.simplify(c) for c in closures]}")


def derive(spec_path, cse_opt=None):
    spec, params, values, ex = load_spec(spec_path)
    order, actuated, passive, qs, frames, bodies, point, gvec, closures = build_model(spec, ex)
    describe(order, frames, bodies, point, gvec, closures, spec)
    t = dynamicsymbols._t
    n, na = len(qs), len(actuated)
    # Lagrangian: sum over bodies of 1/2 m |v_c|^2 + 1/2 J w^2 - V, V = -sum m g . p_c.
    T = 0
    V = 0
    for name, b in bodies.items():
        m, J = ex(b["mass"]), ex(b["inertia"])
        pc = point(name, b["com"])
        vc = pc.diff(t)
        w = frames[name][1].diff(t)
        T += sp.Rational(1, 2) * m * (vc.T * vc)[0] + sp.Rational(1, 2) * J * w**2
        V += -m * (gvec.T * pc)[0]
    Lag = T - V
    t0 = time.time()
    lm = LagrangesMethod(Lag, qs, hol_coneqs=closures)
    lm.form_lagranges_equations()
    M = lm.mass_matrix[:, :n]  # the lambda columns (lam_coeffs^T) dropped
    f = lm.forcing  # M qdd = f (+ multiplier terms): f = -(C qd + G)
    Phi_q = -lm.lam_coeffs  # lam_coeffs = -dPhi/dqdot = -Phi_q
    assert sp.simplify(Phi_q - sp.Matrix(closures).jacobian(qs)) == sp.zeros(len(closures), n)
    print(f"LagrangesMethod: {time.time() - t0:.1f} s")

    # Plain symbols for the C function's inputs.
    qv = sp.symbols(f"q1:{n + 1}")
    qdv = sp.symbols(f"qd1:{n + 1}")
    qddv = sp.symbols(f"qdd1:{n + 1}")
    plain = {}
    for i in range(n):
        plain[qs[i].diff(t, 2)] = qddv[i]
    for i in range(n):
        plain[qs[i].diff(t)] = qdv[i]
    for i in range(n):
        plain[qs[i]] = qv[i]

    def to_plain(e):
        return e.subs(plain)  # dict order: accelerations, then velocities, then coordinates

    M = to_plain(M)
    f = to_plain(f)
    Phi_q = to_plain(Phi_q)
    qd = sp.Matrix(qdv)
    qdd = sp.Matrix(qddv)
    E = M * qdd - f  # = M qdd + C qd + G, tree coordinates
    Phi_a = Phi_q[:, :na]
    Phi_p = Phi_q[:, na:]
    Phi_p_inv = Phi_p.inv(method="ADJ")
    S_p = -Phi_p_inv * Phi_a  # qd_p = S_p qd_a
    bias = (Phi_q * qd).jacobian(qv) * qd  # d/dt(Phi_q) qd
    qd_p = S_p * sp.Matrix(qdv[:na])
    qd_sub = {qdv[na + i]: qd_p[i] for i in range(n - na)}
    qdd_p = -Phi_p_inv * (Phi_a * sp.Matrix(qddv[:na]) + bias.subs(qd_sub))
    qdd_sub = {qddv[na + i]: qdd_p[i] for i in range(n - na)}
    tau = E[:na, :] + S_p.T * E[na:, :]
    tau = tau.subs(qdd_sub).subs(qd_sub)
    tau = tau.subs(values)
    free = set().union(*(e.free_symbols for e in tau))
    inputs = set(qv) | set(qdv[:na]) | set(qddv[:na])
    assert free <= inputs, f"unexpected symbols in tau: {free - inputs}"
    t0 = time.time()
    repl, red = sp.cse(list(tau), optimizations=cse_opt) if cse_opt else sp.cse(list(tau))
    print(f"cse: {time.time() - t0:.1f} s, {len(repl)} intermediates")
    return spec, order, actuated, qv, qdv, qddv, repl, red


def op_breakdown(repl, red):
    exprs = [e for _, e in repl] + list(red)
    visual = sum((sp.count_ops(e, visual=True) for e in exprs), sp.Integer(0))
    counts = {}
    for term in sp.Add.make_args(visual):
        c, s = term.as_coeff_Mul()
        if s != 1:
            counts[str(s)] = counts.get(str(s), 0) + int(c)
    total = sum(sp.count_ops(e) for e in exprs)
    return total, counts


def write_c(out_dir, spec_path, spec, order, actuated, qv, qdv, qddv, repl, red, total, counts):
    na = len(actuated)
    lines = []
    lines.append("/* Generated by tests/anchors/sympy_knee5bar/derive.py from")
    lines.append(f" * {os.path.relpath(spec_path, ROOT)} with SymPy {sp.__version__}:")
    lines.append(" * LagrangesMethod (closure as holonomic constraints), reduced to the actuated")
    lines.append(" * coordinates, numeric parameters, sympy.cse + sympy.ccode. Do not edit. */")
    lines.append("#include <math.h>")
    lines.append('#include "sympy_knee.h"')
    lines.append("")
    lines.append("void sympy_inverse_dynamics(const double q[4], const double qd_a[2],")
    lines.append("                            const double qdd_a[2], double tau[2]) {")
    for i, s in enumerate(qv):
        lines.append(f"    const double {s} = q[{i}];")
    for i in range(na):
        lines.append(f"    const double {qdv[i]} = qd_a[{i}];")
    for i in range(na):
        lines.append(f"    const double {qddv[i]} = qdd_a[{i}];")
    for s, e in repl:
        lines.append(f"    const double {s} = {sp.ccode(e, standard='C99')};")
    for i, e in enumerate(red):
        lines.append(f"    tau[{i}] = {sp.ccode(e, standard='C99')};")
    lines.append("}")
    with open(os.path.join(out_dir, "sympy_knee.c"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    lim = {j["coordinate"]: j.get("limits") for j in spec["joints"]}
    h = ["/* Generated by derive.py. Do not edit. */", "#pragma once", ""]
    h.append("void sympy_inverse_dynamics(const double q[4], const double qd_a[2],")
    h.append("                            const double qdd_a[2], double tau[2]);")
    h.append(f"#define SYMPY_OPS {total}")
    breakdown = ", ".join(f"{k.lower()} {v}" for k, v in sorted(counts.items()))
    h.append(f'#define SYMPY_OPS_BREAKDOWN "{breakdown}"')
    h.append(f'#define SYMPY_VERSION "{sp.__version__}"')
    h.append("/* Joint limits from the spec, model order (Q_MIN[i], Q_MAX[i]); QA* the actuated. */")
    inf = "(1.0 / 0.0)"
    los = [repr(lim[c][0]) if lim.get(c) else "-" + inf for c in order]
    his = [repr(lim[c][1]) if lim.get(c) else inf for c in order]
    h.append(f"#define Q_MIN_INIT {{{', '.join(los)}}}")
    h.append(f"#define Q_MAX_INIT {{{', '.join(his)}}}")
    for i, c in enumerate(actuated):
        lo, hi = lim[c]
        h.append(f"#define QA{i}_MIN {lo!r}  /* {c} */")
        h.append(f"#define QA{i}_MAX {hi!r}")
    with open(os.path.join(out_dir, "sympy_knee.h"), "w") as fh:
        fh.write("\n".join(h) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spec", default=DEFAULT_SPEC)
    ap.add_argument("--out", default=HERE)
    ap.add_argument("--cse-optimizations", default=None,
                    help="passed to sympy.cse as optimizations= (e.g. 'basic'); default: none")
    args = ap.parse_args()
    spec, order, actuated, qv, qdv, qddv, repl, red = derive(args.spec, args.cse_optimizations)
    if order[:2] != ["Q1", "Q2"] or len(order) != 4:
        sys.exit(f"unexpected coordinate order {order}: the C signature assumes Q1..Q4")
    total, counts = op_breakdown(repl, red)
    os.makedirs(args.out, exist_ok=True)
    write_c(args.out, args.spec, spec, order, actuated, qv, qdv, qddv, repl, red, total, counts)
    trig = sum(v for k, v in counts.items() if k in ("SIN", "COS", "TAN", "ATAN2"))
    main_keys = ["ADD", "SUB", "MUL", "NEG", "DIV", "POW"]
    shown = "  ".join(f"{k.lower()} {counts.get(k, 0)}" for k in main_keys)
    other = {k: v for k, v in counts.items() if k not in main_keys}
    print(f"coordinates (model order): {order}")
    print(f"sympy ops: {total}  ({shown}  trig {trig}"
          + "".join(f"  [{k.lower()} {v}]" for k, v in sorted(other.items())) + ")")
    print(f"SYMPY_OPS={total}")
    print(f"wrote {os.path.join(args.out, 'sympy_knee.c')}")


if __name__ == "__main__":
    main()
