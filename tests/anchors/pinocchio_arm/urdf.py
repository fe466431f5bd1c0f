#!/usr/bin/env python3
"""Write a URDF of a shipped spec from the spec's own numbers (model-spec/specs/<spec>.toml is the
source of truth), for the Pinocchio anchor (run.sh).

Same frames as the spec: each joint's origin and rpy are the URDF joint's <origin> (the child
frame = parent * Trans(origin) * Rot(rpy) * Rot(axis, q), which is URDF's convention too, rpy
being Rz(yaw) Ry(pitch) Rx(roll) in both), each body's centre of mass and inertia about it in
the body frame are its <inertial> (URDF's ixy, ixz, iyz are the tensor's entries, as the spec's
are). The ground is the URDF's root link, without inertia, so Pinocchio takes it for the fixed
universe. A planar spec lies in the x-y plane: its revolutes turn about z, its scalar inertia
is izz (ixx and iyy, which do not act on a z-only motion, are set to izz), and its 2-vector
gravity gets a zero z. Closures and prismatic joints are refused (not needed here).

    urdf.py SPEC.toml OUT.urdf       # also prints `gravity gx gy gz` and `limits lo hi ...`
"""
import math
import sys
import tomllib


def evaluator(params):
    """Evaluate the spec's parameter expressions (numbers, names, + - * / ^, pi, sin cos sqrt
    abs) over the parameter values."""
    env = {"pi": math.pi, "sin": math.sin, "cos": math.cos, "sqrt": math.sqrt, "abs": abs}
    env.update(params)

    def ev(x):
        if isinstance(x, (int, float)):
            return float(x)
        return float(eval(str(x).replace("^", "**"), {"__builtins__": {}}, env))

    return ev


def parameters(spec):
    values = {}
    for name, p in spec.get("parameters", {}).items():
        ev = evaluator(values)
        values[name] = ev(p["value"]) if "value" in p else ev(p["expr"])
    return values


def fmt(v):
    return " ".join(repr(float(x)) for x in v)


def main():
    src, out = sys.argv[1], sys.argv[2]
    with open(src, "rb") as f:
        spec = tomllib.load(f)
    model = spec["model"]
    planar = model["kind"] == "planar"
    if spec.get("closures"):
        sys.exit(f"{src}: closures are not supported by this URDF writer")
    ev = evaluator(parameters(spec))
    gravity = [ev(g) for g in model.get("gravity", [0.0, 0.0, 0.0] if not planar else [0.0, 0.0])]
    if planar:
        gravity = gravity + [0.0]
    lines = ['<?xml version="1.0"?>', f'<robot name="{model["name"]}">', '  <link name="ground"/>']
    for b in spec["bodies"]:
        com = [ev(c) for c in b.get("com", [0.0] * (2 if planar else 3))]
        if planar:
            izz = ev(b["inertia"])
            com = com + [0.0]
            i = [izz, izz, izz, 0.0, 0.0, 0.0]
        else:
            i = [ev(c) for c in b["inertia"]]
        lines += [
            f'  <link name="{b["name"]}">',
            "    <inertial>",
            f'      <origin xyz="{fmt(com)}" rpy="0 0 0"/>',
            f'      <mass value="{ev(b["mass"])!r}"/>',
            f'      <inertia ixx="{i[0]!r}" iyy="{i[1]!r}" izz="{i[2]!r}" ixy="{i[3]!r}" '
            f'ixz="{i[4]!r}" iyz="{i[5]!r}"/>',
            "    </inertial>",
            "  </link>",
        ]
    limits = []
    for j in spec["joints"]:
        if j["type"] != "revolute":
            sys.exit(f"{src}: joint {j['coordinate']}: only revolutes are supported")
        if planar:
            origin = [ev(c) for c in j.get("origin", [0.0, 0.0])] + [0.0]
            rpy = [0.0, 0.0, ev(j.get("angle", 0.0))]
            axis = [0.0, 0.0, 1.0]
        else:
            origin = [ev(c) for c in j.get("origin", [0.0, 0.0, 0.0])]
            rpy = [ev(c) for c in j.get("rpy", [0.0, 0.0, 0.0])]
            axis = [ev(c) for c in j["axis"]]
            n = math.sqrt(sum(a * a for a in axis))
            axis = [a / n for a in axis]
        lo, hi = j.get("limits", [-math.pi, math.pi])
        limits += [lo, hi]
        lines += [
            f'  <joint name="{j.get("name", j["coordinate"])}" type="revolute">',
            f'    <parent link="{j["parent"]}"/>',
            f'    <child link="{j["child"]}"/>',
            f'    <origin xyz="{fmt(origin)}" rpy="{fmt(rpy)}"/>',
            f'    <axis xyz="{fmt(axis)}"/>',
            f'    <limit lower="{lo!r}" upper="{hi!r}" effort="1000" velocity="100"/>',
            "  </joint>",
        ]
    lines.append("</robot>")
    with open(out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print("gravity", fmt(gravity))
    print("limits", fmt(limits))


if __name__ == "__main__":
    main()
