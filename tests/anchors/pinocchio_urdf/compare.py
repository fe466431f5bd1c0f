"""Pinocchio's buildModelFromUrdf against `model-gen import` of the same URDF.

For random states: Pinocchio's crba (M) and rnea (tau) of the URDF, and `model-gen eval --json`
of the spec that `model-gen import` wrote from it (M, tau at the same q, qd, qdd). Joints are
matched by name. Prints the worst relative differences and exits 1 above 1e-9.

    compare.py URDF SPEC MODEL_GEN [STATES]
"""

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin


def main():
    urdf, spec, model_gen = sys.argv[1:4]
    states = int(sys.argv[4]) if len(sys.argv) > 4 else 20
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    names = list(model.names)[1:]
    ours0 = json.loads(subprocess.run([model_gen, "eval", spec, "--json"], check=True,
                                      capture_output=True, text=True).stdout)
    # Our coordinate k is Pinocchio's joint order[k].
    order = [names.index(c) for c in ours0["coordinates"]]
    rng = np.random.default_rng(20261217)
    worst_m = worst_tau = 0.0
    for _ in range(states):
        q = rng.uniform(-np.pi, np.pi, model.nq)
        v = rng.uniform(-2.0, 2.0, model.nv)
        a = rng.uniform(-3.0, 3.0, model.nv)
        tau_pin = pin.rnea(model, data, q, v, a).copy()
        m_pin = pin.crba(model, data, q).copy()
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        ours = json.loads(
            subprocess.run(
                [model_gen, "eval", spec, "--json",
                 "--q", ",".join(repr(float(q[i])) for i in order),
                 "--qd", ",".join(repr(float(v[i])) for i in order),
                 "--qdd", ",".join(repr(float(a[i])) for i in order)],
                check=True, capture_output=True, text=True).stdout)
        back = [order.index(i) for i in range(len(names))]
        tau = np.array(ours["tau"])[back]
        m = np.array(ours["M"])[np.ix_(back, back)]
        worst_m = max(worst_m, np.abs(m - m_pin).max() / np.abs(m_pin).max())
        worst_tau = max(worst_tau, np.abs(tau - tau_pin).max() / max(1.0, np.abs(tau_pin).max()))
    print(f"pinocchio {pin.__version__} buildModelFromUrdf vs model-gen import, {states} states, "
          f"{model.nq} joints: M worst relative {worst_m:.1e}, tau (rnea) worst relative {worst_tau:.1e}")
    sys.exit(0 if max(worst_m, worst_tau) < 1e-9 else 1)


main()
