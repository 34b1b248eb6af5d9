"""The Chaplygin sleigh against its closed form (pin_nh.references.chaplygin_sleigh*).

The sleigh's parameters are read from its URDF with ElementTree (not through Pinocchio), so
the reference does not share the model-loading path with the simulation.
"""
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pin_nh import cli, references
from pin_nh.model import robots_dir
from pin_nh.scene import get_scene

URDF = robots_dir() / "chaplygin_sleigh" / "chaplygin_sleigh.urdf"
TOML = robots_dir() / "chaplygin_sleigh" / "chaplygin_sleigh.toml"


def urdf_parameters():
    """m, I (about the CoM, vertical), a (CoM ahead of the blade), b (root ahead of the blade)."""
    root = ET.parse(URDF).getroot()
    body = next(link for link in root.iter("link") if link.get("name") == "body")
    inertial = body.find("inertial")
    m = float(inertial.find("mass").get("value"))
    izz = float(inertial.find("inertia").get("izz"))
    com_x = float(inertial.find("origin").get("xyz").split()[0])
    joint = next(j for j in root.iter("joint") if j.get("name") == "blade_joint")
    blade_x = float(joint.find("origin").get("xyz").split()[0])
    return m, izz, com_x - blade_x, -blade_x


@pytest.fixture(scope="module")
def scene():
    return get_scene("chaplygin_sleigh")


@pytest.fixture(scope="module")
def initial(scene):
    """Blade speed and turning rate of the scene's initial state (root twist at b ahead)."""
    m, inertia, a, b = urdf_parameters()
    vx, vy, w = scene.v0
    assert vy == pytest.approx(b * w, abs=1e-15), "the scene's initial state must satisfy the skate constraint"
    return dict(mass=m, inertia=inertia, a=a, v0=vx, omega0=w), b


@pytest.fixture(scope="module")
def rk4_run(scene):
    return scene.run(integrator="rk4", dt=1e-3, T=10.0, stabilizer="velocity_correction")


def test_reference_solves_the_reduced_equations(initial):
    """v̇ = a ω², ω̇ = -(m a / J) v ω and E = ½ m v² + ½ J ω² along the closed form."""
    p, _ = initial
    t = np.linspace(0.0, 10.0, 41)
    d = 1e-5
    v, w, th = references.chaplygin_sleigh_velocity(t, **p)
    vp, wp, thp = references.chaplygin_sleigh_velocity(t + d, **p)
    vm, wm, thm = references.chaplygin_sleigh_velocity(t - d, **p)
    J = p["inertia"] + p["mass"] * p["a"] ** 2
    np.testing.assert_allclose((vp - vm) / (2 * d), p["a"] * w ** 2, atol=1e-9)
    np.testing.assert_allclose((wp - wm) / (2 * d), -(p["mass"] * p["a"] / J) * v * w, atol=1e-9)
    np.testing.assert_allclose((thp - thm) / (2 * d), w, atol=1e-9)
    E = 0.5 * p["mass"] * v ** 2 + 0.5 * J * w ** 2
    np.testing.assert_allclose(E, E[0], rtol=1e-14)
    assert v[0] == pytest.approx(p["v0"], abs=1e-15) and w[0] == pytest.approx(p["omega0"], abs=1e-15)


def test_skate_row_is_the_blade_sideways_speed(scene):
    """With the root b ahead of the blade, the blade's sideways speed is vy - b ω."""
    _, _, _, b = urdf_parameters()
    system = scene.system()
    rng = np.random.default_rng(3)
    for _ in range(5):
        yaw = rng.uniform(-math.pi, math.pi)
        q = np.array([rng.normal(), rng.normal(), math.cos(yaw), math.sin(yaw)])
        B, c = system.evaluate(0.0, q)
        np.testing.assert_allclose(B, [[0.0, 1.0, -b]], atol=1e-15)
        assert c[0] == 0.0


def test_rk4_matches_closed_form(rk4_run, initial):
    """Acceptance: RK4 h = 1e-3, T = 10, velocity correction: |v - v_e|, |ω - ω_e| <= 1e-8,
    skate residual <= 1e-14 at every step; positions against quadrature."""
    tr = rk4_run
    p, b = initial
    assert tr.status == "ok", tr.message
    assert len(tr) == 10001
    v_e, w_e, th_e = references.chaplygin_sleigh_velocity(tr.t, **p)
    assert np.max(np.abs(tr.v[:, 0] - v_e)) <= 1e-8
    assert np.max(np.abs(tr.v[:, 2] - w_e)) <= 1e-8
    assert np.max(tr.constraint_residual) <= 1e-14
    # sanity of the scenario: it turns round (v changes sign) and ends almost straight
    assert v_e[0] < 0 < v_e[-1] and abs(w_e[-1]) < 1e-5 * abs(w_e).max()
    idx = np.arange(0, len(tr), 1000)
    q_e, _ = references.chaplygin_sleigh(tr.t[idx], root_offset=b, **p)
    q = tr.q[idx]
    assert np.max(np.hypot(q[:, 0] - q_e[:, 0], q[:, 1] - q_e[:, 1])) <= 1e-8
    dth = np.arctan2(q[:, 3] * q_e[:, 2] - q[:, 2] * q_e[:, 3], q[:, 2] * q_e[:, 2] + q[:, 3] * q_e[:, 3])
    assert np.max(np.abs(dth)) <= 1e-10
    H = tr.energy
    assert np.max(np.abs(H - H[0])) <= 1e-12 * abs(H[0])


def test_rk4_order_four_on_the_planar_group(scene, initial):
    """The planar root is not a vector space: RK4 keeps order 4 only through the chart
    (pin.dDifference); a stage update that ignored it would show order 2 in q."""
    p, b = initial
    T = 5.0
    q_e, v_e = references.chaplygin_sleigh(np.array([T]), root_offset=b, **p)
    q_e, v_e = q_e[0], v_e[0]
    hs = [0.1, 0.05, 0.025]
    eq, ev = [], []
    for h in hs:
        tr = scene.run(integrator="rk4", dt=h, T=T, stabilizer="none")
        q = tr.q[-1]
        dth = math.atan2(q[3] * q_e[2] - q[2] * q_e[3], q[2] * q_e[2] + q[3] * q_e[3])
        eq.append(math.hypot(q[0] - q_e[0], q[1] - q_e[1]) + abs(dth))
        ev.append(np.linalg.norm(tr.v[-1] - v_e))
    order_q = np.log2(np.array(eq[:-1]) / np.array(eq[1:]))
    order_v = np.log2(np.array(ev[:-1]) / np.array(ev[1:]))
    assert np.all((order_q > 3.8) & (order_q < 4.3)), order_q
    assert np.all(order_v > 3.8), order_v


@pytest.mark.parametrize("target", ["chaplygin_sleigh", str(TOML)])
def test_scene_runs_from_cli(target, tmp_path):
    rc = cli.main(["run", target, "--T", "0.2", "--quiet", "--out", str(tmp_path)])
    assert rc == 0
    assert (tmp_path / "trajectory.npz").is_file()


def test_rk4_keeps_order_four_in_q_down_to_fine_steps(scene, initial):
    """Pinocchio 4.1's SE(2) log Jacobian loses up to 5e-9 of a stage velocity at turns of
    1e-4..1e-2 rad per stage, which once put a floor of 2.9e-10 under the configuration error
    from dt = 0.002 on; with the chart map of our own the q error keeps falling at order 4."""
    p, b = initial
    errs = []
    hs = (0.005, 0.0025, 0.00125)
    for h in hs:
        tr = scene.run(integrator="rk4", dt=h, T=10.0, save_every=int(round(0.5 / h)))
        q_e, _ = references.chaplygin_sleigh(tr.t, root_offset=b, **p)
        errs.append(np.abs(tr.q - q_e).max())
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((order > 3.7) & (order < 4.3)), (errs, order)
    assert errs[-1] < 1e-11
