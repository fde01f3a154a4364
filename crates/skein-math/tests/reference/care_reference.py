"""Reference solutions of the continuous algebraic Riccati equation from an
independent solver (python-control's `care`, SLICOT SB02MD through slycot).

Regenerate with:  pip install control==0.10.2 slycot==0.7.1 numpy
                  python care_reference.py > care_reference.json
"""
import json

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

print(json.dumps({"solver": f"python-control {control.__version__} care (slycot)", "cases": cases}, indent=1))
