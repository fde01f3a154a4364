"""Reference solutions of the continuous algebraic Riccati equation from an
independent solver (python-control's `care`, SLICOT SB02MD through slycot).

Regenerate with:  pip install control==0.10.2 slycot==0.7.1 numpy
                  python care_reference.py > care_reference.json
Check the frozen file against a fresh solve (.ci/run does):
                  python care_reference.py --check care_reference.json
"""
import json
import sys

import control
import numpy as np


def case(name, a, b, q, r):
    x, _, _ = control.care(a, b, q, r)
    return {"name": name, "a": a.tolist(), "b": b.tolist(), "q": q.tolist(), "r": r.tolist(), "p": x.tolist()}


rng = np.random.default_rng(20261213)
cases = []

# The formation design model: double integrator per axis, three axes, Q = 16 CᵀC.
a = np.kron(np.array([[0.0, 1.0], [0.0, 0.0]]), np.eye(3))
b = np.kron(np.array([[0.0], [1.0]]), np.eye(3))
c = np.kron(np.array([[1.0, 0.0]]), np.eye(3))
cases.append(case("formation_q16", a, b, 16.0 * c.T @ c, np.eye(3)))

# An unstable, coupled 4-state plant with two inputs, dense Q and R.
a = rng.normal(size=(4, 4)) + 0.5 * np.eye(4)
b = rng.normal(size=(4, 2))
m = rng.normal(size=(4, 4))
q = m @ m.T + 0.1 * np.eye(4)
n = rng.normal(size=(2, 2))
r = n @ n.T + 0.5 * np.eye(2)
cases.append(case("random_unstable_4x2", a, b, q, r))

# Double integrator with velocity damping and a rate weight.
a = np.array([[0.0, 1.0], [0.0, -0.3]])
b = np.array([[0.0], [2.0]])
q = np.array([[9.0, 0.5], [0.5, 1.0]])
cases.append(case("damped_weighted_2x1", a, b, q, np.array([[0.2]])))

# A lightly damped oscillator pair (6 states, 2 inputs).
w1, w2 = 2.0, 5.0
a = np.zeros((6, 6))
a[0, 1] = 1.0
a[1, 0] = -w1 * w1
a[1, 1] = -0.02
a[2, 3] = 1.0
a[3, 2] = -w2 * w2
a[3, 3] = -0.05
a[4, 5] = 1.0
a[1, 2] = 0.3
b = np.zeros((6, 2))
b[1, 0] = 1.0
b[3, 1] = 1.0
b[5, 1] = 0.5
cases.append(case("oscillators_6x2", a, b, np.diag([10.0, 1.0, 10.0, 1.0, 5.0, 1.0]), np.eye(2)))

doc = {"solver": f"python-control {control.__version__} care (slycot)", "cases": cases}


def check(frozen_path):
    """Exit 1 unless the frozen file holds the same cases, inputs and solutions (to
    1e-10 relative: LAPACK builds may differ in the last digits)."""
    frozen = json.load(open(frozen_path))
    if [c["name"] for c in frozen["cases"]] != [c["name"] for c in cases]:
        sys.exit(f"{frozen_path}: cases {[c['name'] for c in frozen['cases']]}, now {[c['name'] for c in cases]}")
    worst = 0.0
    for old, new in zip(frozen["cases"], cases):
        for key in ("a", "b", "q", "r"):
            if not np.array_equal(np.array(old[key]), np.array(new[key])):
                sys.exit(f"{frozen_path}: case {new['name']}: input {key} differs from the generator's")
        p_old, p_new = np.array(old["p"]), np.array(new["p"])
        rel = np.max(np.abs(p_old - p_new)) / np.max(np.abs(p_new))
        worst = max(worst, rel)
        if not rel < 1e-10:
            sys.exit(f"{frozen_path}: case {new['name']}: P differs by {rel:.2e} relative")
    print(f"{frozen_path}: {len(cases)} cases as {doc['solver']} solves them now "
          f"(largest relative difference {worst:.1e})")


if len(sys.argv) == 3 and sys.argv[1] == "--check":
    check(sys.argv[2])
else:
    print(json.dumps(doc, indent=1))
