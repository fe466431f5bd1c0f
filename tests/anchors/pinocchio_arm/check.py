#!/usr/bin/env python3
"""Pinocchio's Python bindings against the generated code (run.sh, step 3): at random states of
each arm, Pinocchio's rnea, crba and aba on the URDF that urdf.py wrote from the spec must equal
the generated inverse_dynamics, mass_matrix and forward_dynamics, called through the ffi crate's
cdylib with ctypes. Error: max |a - b| / max(1, |b|) per entry; the bound is 1e-9.

    check.py LIBFFI.so ARM URDF GX GY GZ LO1 HI1 ... [--states K] [--save MODEL.txt]

With --save, the parsed model (gravity set) is written with Model.saveToText: the C++ harness
times that very model.
"""
import argparse
import ctypes
import sys

import numpy as np
import pinocchio as pin

BOUND = 1e-9


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("lib")
    ap.add_argument("arm")
    ap.add_argument("urdf")
    ap.add_argument("gravity", type=float, nargs=3)
    ap.add_argument("limits", type=float, nargs="+")
    ap.add_argument("--states", type=int, default=20)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--save", help="write the parsed model (gravity set) here, Model.saveToText")
    a = ap.parse_args()

    lib = ctypes.CDLL(a.lib)
    n = getattr(lib, f"{a.arm}_n")
    n.restype = ctypes.c_size_t
    n = n()
    dp = ctypes.POINTER(ctypes.c_double)
    idyn = getattr(lib, f"{a.arm}_inverse_dynamics")
    idyn.argtypes = [dp, dp, dp, dp]
    mass = getattr(lib, f"{a.arm}_mass_matrix")
    mass.argtypes = [dp, dp]
    fdyn = getattr(lib, f"{a.arm}_forward_dynamics")
    fdyn.argtypes = [dp, dp, dp, dp]

    model = pin.buildModelFromUrdf(a.urdf)
    model.gravity.linear = np.array(a.gravity)
    data = model.createData()
    if a.save:
        model.saveToText(a.save)
    assert model.nq == n and model.nv == n, (model.nq, model.nv, n)
    lo = np.array(a.limits[0::2])
    hi = np.array(a.limits[1::2])
    assert len(lo) == n

    def ptr(x):
        return x.ctypes.data_as(dp)

    rng = np.random.default_rng(a.seed)
    worst = {"rnea": 0.0, "crba": 0.0, "aba": 0.0}
    rel = lambda x, y: float(np.max(np.abs(x - y) / np.maximum(1.0, np.abs(y))))
    for _ in range(a.states):
        q = rng.uniform(lo, hi)
        v = rng.uniform(-2.0, 2.0, n)
        acc = rng.uniform(-5.0, 5.0, n)
        tau_pin = pin.rnea(model, data, q, v, acc).copy()
        tau = np.zeros(n)
        assert idyn(ptr(q), ptr(v), ptr(acc), ptr(tau)) == 0
        worst["rnea"] = max(worst["rnea"], rel(tau, tau_pin))
        m_pin = pin.crba(model, data, q).copy()
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T  # crba fills the upper triangle
        m = np.zeros((n, n))
        mass(ptr(q), ptr(m))
        worst["crba"] = max(worst["crba"], rel(m, m_pin))
        t = rng.uniform(-20.0, 20.0, n)
        qdd_pin = pin.aba(model, data, q, v, t).copy()
        qdd = np.zeros(n)
        assert fdyn(ptr(q), ptr(v), ptr(t), ptr(qdd)) == 0
        worst["aba"] = max(worst["aba"], rel(qdd, qdd_pin))
    ok = all(w <= BOUND for w in worst.values())
    print(
        f"python check {a.arm}: {a.states} states, pinocchio {pin.__version__}: "
        f"max rel |d| rnea vs inverse_dynamics {worst['rnea']:.2e}, "
        f"crba vs mass_matrix {worst['crba']:.2e}, aba vs forward_dynamics {worst['aba']:.2e} "
        f"(bound {BOUND:g}): {'ok' if ok else 'FAILED'}"
    )
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
