"""Property-based tests of the velocity correction (Eq. 14/16) on random states.

For random wheel and skate configurations and velocities of any scale: the corrected velocity
satisfies B v + c = 0 to round-off relative to the velocity's scale, the correction is
idempotent, and with the mass metric and c = 0 it never increases the kinetic energy; it
removes exactly ½ dvᵀ M dv (the correction is M-orthogonal to the admissible velocities).
"""
import math

import numpy as np
import pinocchio as pin
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from conftest import tilted_wheel_model
from pin_nh.constraints import RollingContact, SkateContact
from pin_nh.dynamics import ConstrainedSystem
from pin_nh.model import Robot
from pin_nh.scene import get_scene

EPS = np.finfo(float).eps
SETTINGS = settings(max_examples=50, deadline=None)

angle = st.floats(-10.0, 10.0)
unit = st.floats(-1.0, 1.0)
scale = st.floats(-6.0, 6.0).map(lambda k: 10.0 ** k)   # velocities from 1e-6 to 1e6


def vectors(n):
    return st.lists(unit, min_size=n, max_size=n).map(np.array)


_WHEEL = Robot("builtin:rolling_wheel")
_TILTED = tilted_wheel_model()
_SLEIGH = get_scene("chaplygin_sleigh")
_DIFF = get_scene("diff_drive")

SYSTEMS = {
    "wheel": ConstrainedSystem(_WHEEL, [RollingContact(_WHEEL, "theta", 1.0)]),
    "tilted": ConstrainedSystem(_TILTED, [RollingContact(_TILTED, "wheel", 0.3)]),
    "sleigh": _SLEIGH.system(),
    "diff_drive": _DIFF.system(),       # six rows of rank five (coaxial wheels) + a caster
    "belt": ConstrainedSystem(_SLEIGH.robot, [SkateContact(
        _SLEIGH.robot, "blade", (1.0, 0.0, 0.0), ground_velocity=lambda t: (0.3 * math.cos(t), 0.5 * math.sin(2 * t)))]),
}


def _planar(x, y, yaw):
    return [x, y, math.cos(yaw), math.sin(yaw)]


@st.composite
def states(draw, name):
    """(t, q, v) for one of SYSTEMS; v has a random direction and a random scale."""
    system = SYSTEMS[name]
    model = system.model
    if name == "wheel":
        q = np.array(draw(st.lists(angle, min_size=4, max_size=4)))
    elif name == "tilted":
        quat = draw(vectors(4))
        assume(np.linalg.norm(quat) > 0.1)
        quat = quat / np.linalg.norm(quat)
        q = np.concatenate([draw(vectors(3)), quat, [draw(angle)]])
        R = pin.Quaternion(*quat[[3, 0, 1, 2]]).toRotationMatrix()
        assume(abs(R[2, 1]) < 0.99)          # the axle (fork y axis) is not vertical
    else:
        q = pin.neutral(model)
        root = model.joints[model.getJointId("root_joint")]
        q[root.idx_q:root.idx_q + 4] = _planar(draw(unit) * 5, draw(unit) * 5, draw(angle))
        for j in model.joints[2:]:
            if j.nq == 2:                     # continuous joint: cos, sin
                a = draw(angle)
                q[j.idx_q:j.idx_q + 2] = [math.cos(a), math.sin(a)]
            elif j.nq == 1:
                q[j.idx_q] = draw(angle)
    v = draw(vectors(model.nv)) * draw(scale)
    assume(np.linalg.norm(v) > 0)
    t = draw(st.floats(0.0, 100.0))
    return t, q, v


def _violation(system, t, q, v):
    B, c = system.evaluate(t, q)
    return np.linalg.norm(B @ v + c), np.linalg.norm(B, 2), np.linalg.norm(c)


def _check_projection(name, t, q, v, metric):
    system = SYSTEMS[name]
    system.select_rows(t, q)
    v1 = system.project(t, q, v, metric)
    r1, nB, nc = _violation(system, t, q, v1)
    vscale = nB * max(np.linalg.norm(v), np.linalg.norm(v1)) + nc
    assert r1 <= 200 * EPS * vscale, (r1, vscale)
    v2 = system.project(t, q, v1, metric)
    # a second correction only moves v by round-off (amplified by cond(B M⁻¹ Bᵀ), ~100 here)
    assert np.linalg.norm(v2 - v1) <= 1000 * EPS * max(np.linalg.norm(v), np.linalg.norm(v1), nc / nB), \
        "not idempotent"
    return system, v1


SCLERONOMIC_CASES = st.sampled_from(["wheel", "tilted", "sleigh", "diff_drive"]).flatmap(
    lambda n: st.tuples(st.just(n), states(n)))


@SETTINGS
@given(st.sampled_from(sorted(SYSTEMS)).flatmap(lambda n: st.tuples(st.just(n), states(n))),
       st.sampled_from(["mass", "euclidean"]))
def test_projection_residual_and_idempotence(case, metric):
    name, (t, q, v) = case
    _check_projection(name, t, q, v, metric)


@SETTINGS
@given(SCLERONOMIC_CASES)
def test_mass_projection_never_adds_kinetic_energy(case):
    name, (t, q, v) = case
    system, v1 = _check_projection(name, t, q, v, "mass")
    assert not system.rheonomic
    T0, T1 = system.kinetic_energy(q, v), system.kinetic_energy(q, v1)
    assert T1 <= T0 * (1 + 100 * EPS)
    M = pin.crba(system.model, system.data, q)
    dv = v1 - v
    # Pythagoras in the M metric: T0 = T1 + ½ dvᵀ M dv
    assert abs(T0 - T1 - 0.5 * dv @ M @ dv) <= 1e-12 * T0


@SETTINGS
@given(SCLERONOMIC_CASES)
def test_euclidean_projection_never_lengthens_v(case):
    name, (t, q, v) = case
    _, v1 = _check_projection(name, t, q, v, "euclidean")
    assert np.linalg.norm(v1) <= np.linalg.norm(v) * (1 + 100 * EPS)
