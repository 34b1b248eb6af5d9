"""Integrators and configuration updates on the Lie group."""
import math

import numpy as np
import pinocchio as pin
import pytest

from pin_nh.errors import InputError
from pin_nh.integrators import Space, make_integrator


def planar_model():
    m = pin.Model()
    m.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "root_joint")
    m.addJoint(1, pin.JointModelRY(), pin.SE3.Identity(), "wheel")
    return m


@pytest.mark.parametrize("phi", [0.7, 1e-3, 1e-6, 1e-8, 1e-12, 0.0, -2e-9])
def test_planar_step_keeps_the_sideways_displacement_of_small_turns(phi):
    """q ∘ exp(vx, vy, φ) in closed form: the chord of the arc, (sin φ/φ, (1 - cos φ)/φ)."""
    model = planar_model()
    space = Space(model, vector_space=False)
    yaw = 0.4
    q = np.array([0.3, -0.2, math.cos(yaw), math.sin(yaw), 0.1])
    vx, vy = 1e-3, 2e-4
    out = space.advance(q, np.array([vx, vy, phi, 0.25]))
    if phi == 0:
        a, b = 1.0, 0.0
    else:   # series where they are exact to double precision
        a = 1 - phi ** 2 / 6 + phi ** 4 / 120 if abs(phi) <= 1e-3 else math.sin(phi) / phi
        b = phi / 2 - phi ** 3 / 24 + phi ** 5 / 720 if abs(phi) <= 1e-3 else (1 - math.cos(phi)) / phi
    dx, dy = a * vx - b * vy, b * vx + a * vy
    ex = math.cos(yaw) * dx - math.sin(yaw) * dy
    ey = math.sin(yaw) * dx + math.cos(yaw) * dy
    # the displacement to 1e-10 relative: losing the sideways 5e-12 at φ = 1e-8 fails this
    assert out[0] - 0.3 == pytest.approx(ex, rel=1e-10, abs=1e-18)
    assert out[1] + 0.2 == pytest.approx(ey, rel=1e-10, abs=1e-18)
    assert math.atan2(out[3], out[2]) == pytest.approx(yaw + phi, abs=1e-15)
    assert out[4] == pytest.approx(0.35, abs=1e-16)
    # it agrees with pin.integrate wherever that one is accurate
    if abs(phi) > 1e-2:
        np.testing.assert_allclose(out, pin.integrate(model, q, np.array([vx, vy, phi, 0.25])), atol=1e-15)


def test_unknown_integrator_lists_the_valid_ones():
    with pytest.raises(InputError, match="rk4"):
        make_integrator("rk5")
    with pytest.raises(InputError, match="DOP853"):
        make_integrator("scipy:DOP54")


def test_rhs_and_projection_return_arrays_that_later_calls_leave_alone():
    """The hot path keeps Pinocchio's results without copying: they must be fresh arrays."""
    import pin_nh
    scene = pin_nh.get_scene("rolling_wheel")
    system = scene.system()
    q, v = scene.q0, scene.v0
    a1, _ = system.rhs(0.0, q, v)
    kept = a1.copy()
    system.rhs(0.5, q, 2 * v)
    np.testing.assert_array_equal(a1, kept)
    v1 = system.project(0.0, q, v)
    kept = v1.copy()
    system.project(0.0, q, 3 * v)
    np.testing.assert_array_equal(v1, kept)
