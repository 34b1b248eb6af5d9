"""The rolling disk (thin coin) against hand-derived references (pin_nh.references.rolling_disk_*).

Geometry and parameters are read from the URDF with ElementTree and checked against closed
forms written here from the coordinates' definition (contact point (x, y, 0), centre r above it
along the tilted up axis, rolling ẋ = r θ̇ cos ψ, ẏ = r θ̇ sin ψ), independent of Pinocchio.
"""
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from pin_nh import cli, references
from pin_nh.constraints import RollingContact
from pin_nh.dynamics import ConstrainedSystem
from pin_nh.errors import ConstraintError
from pin_nh.model import robots_dir
from pin_nh.scene import get_scene, load_scene
from pin_nh.simulate import simulate

URDF = robots_dir() / "rolling_disk" / "rolling_disk.urdf"
TOML = robots_dir() / "rolling_disk" / "rolling_disk.toml"
DEMOS = Path(__file__).resolve().parents[1] / "demos" / "scenes"
G = 9.81
X, Y, PSI, PHI, THETA = range(5)


def urdf_parameters():
    """Radius (spin-joint height above the lean axis), mass and principal moments of the disk."""
    root = ET.parse(URDF).getroot()
    spin = next(j for j in root.iter("joint") if j.get("name") == "spin")
    r = float(spin.find("origin").get("xyz").split()[2])
    disk = next(link for link in root.iter("link") if link.get("name") == "disk")
    m = float(disk.find("inertial/mass").get("value"))
    inertia = disk.find("inertial/inertia")
    return r, m, {k: float(inertia.get(k)) for k in ("ixx", "iyy", "izz")}


R, MASS, _ = urdf_parameters()


def centre(q):
    """Disk centre from the coordinates' definition: (x, y, 0) + r z'', z'' the tilted up axis."""
    s, c = math.sin(q[PHI]), math.cos(q[PHI])
    return np.array([q[X] + R * s * math.sin(q[PSI]), q[Y] - R * s * math.cos(q[PSI]), R * c])


@pytest.fixture(scope="module")
def scene():
    return get_scene("rolling_disk")


def test_urdf_is_a_thin_disk():
    r, m, inertia = urdf_parameters()
    root = ET.parse(URDF).getroot()
    cyl = [float(c.get("radius")) for c in root.iter("cylinder")]
    assert cyl and all(x == r for x in cyl)
    assert inertia["ixx"] == pytest.approx(m * r * r / 4, rel=1e-12)
    assert inertia["izz"] == pytest.approx(m * r * r / 4, rel=1e-12)
    assert inertia["iyy"] == pytest.approx(m * r * r / 2, rel=1e-12)   # axle = y


def closed_form_B(q):
    """Rolling in these coordinates: ẋ - r θ̇ cos ψ = 0, ẏ - r θ̇ sin ψ = 0 (rows in world x, y)."""
    B = np.zeros((2, 5))
    B[0, X] = B[1, Y] = 1.0
    B[0, THETA] = -R * math.cos(q[PSI])
    B[1, THETA] = -R * math.sin(q[PSI])
    return B


def same_constraint(B, Bc):
    """T with B = T Bc (T invertible): B and the closed form describe the same constraint,
    whatever basis of rows the contact uses."""
    T = B @ np.linalg.pinv(Bc)
    np.testing.assert_allclose(T @ Bc, B, atol=1e-14)
    assert abs(np.linalg.det(T)) > 1e-6
    return T


def test_contact_point_is_on_the_ground_below_the_coordinates(scene):
    """For every lean, the rolling contact's point is (x, y, 0), the centre is r above it
    along the tilted up axis, and B spans the rows of the upright wheel's
    [I2, 0, 0, -r (cos ψ, sin ψ)]: the contact point moves like an upright wheel's."""
    robot = scene.robot
    con = next(c for c in scene.constraints if isinstance(c, RollingContact))
    system = scene.system()
    model, data = robot.model, robot.data
    rng = np.random.default_rng(7)
    jid = robot.joint_id("spin")
    for lean in np.linspace(-1.5, 1.5, 13):
        q = np.array([rng.normal(), rng.normal(), rng.uniform(-4, 4), lean, rng.uniform(-4, 4)])
        pin.forwardKinematics(model, data, q)
        np.testing.assert_allclose(con.point(model, data), [q[X], q[Y], 0.0], atol=1e-14)
        np.testing.assert_allclose(data.oMi[jid].translation, centre(q), atol=1e-14)
        B, c = system.evaluate(0.0, q)
        same_constraint(np.array(B), closed_form_B(q))
        assert not np.any(c)


def test_flat_disk_is_reported(scene):
    system = scene.system()
    q = np.array([0.0, 0.0, 0.3, 0.5 * math.pi, 0.0])
    with pytest.raises(ConstraintError, match="flat"):
        system.evaluate(0.0, q)


def test_drift_matches_central_difference_along_the_flow(scene):
    """Ḃ v of the disk's rolling contact (leaning, spinning, turning, lean changing) equals
    d/ds [B(q ⊕ s v) (v + s a)] - B a at s = 0 (central difference, ε = 1e-5), and the closed
    form r ψ̇ θ̇ (sin ψ, -cos ψ) of the world-axes rows, mapped to the contact's rows (B = T Bc
    gives Ḃ v = T Ḃc v + Ṫ Bc v, and Bc v = 0 on the constraint)."""
    system = scene.system()
    model = scene.robot.model
    rng = np.random.default_rng(11)
    eps = 1e-5
    for _ in range(6):
        q = np.array([rng.normal(), rng.normal(), rng.uniform(-3, 3), rng.uniform(-1.0, 1.0), rng.uniform(-3, 3)])
        v = rng.normal(size=5) * np.array([1.0, 1.0, 2.0, 1.5, 8.0])
        a = rng.normal(size=5)
        B0, _, drift = (np.array(x) for x in system.evaluate(0.0, q, v, drift=True))

        def g(s):
            B, c = system.evaluate(0.0, pin.integrate(model, q, s * v))
            return B @ (v + s * a) + c

        fd = (g(eps) - g(-eps)) / (2 * eps) - B0 @ a
        scale = 1.0 + np.abs(drift).max()
        np.testing.assert_allclose(drift, fd, atol=1e-8 * scale)
        T = same_constraint(B0, closed_form_B(q))
        v[X] = R * v[THETA] * math.cos(q[PSI])       # a velocity on the constraint
        v[Y] = R * v[THETA] * math.sin(q[PSI])
        _, _, drift = system.evaluate(0.0, q, v, drift=True)
        closed = R * v[PSI] * v[THETA] * np.array([math.sin(q[PSI]), -math.cos(q[PSI])])
        np.testing.assert_allclose(drift, T @ closed, atol=1e-13 * scale)


def test_builtin_scene_is_the_reference_steady_circle(scene):
    st = references.rolling_disk_steady_circle(R, scene.q0[PHI], scene.v0[PSI], G)
    assert scene.q0[PSI] == 0.0 and scene.v0[PHI] == 0.0
    assert scene.v0[THETA] == pytest.approx(st["spin_rate"], rel=1e-15)
    assert scene.v0[X] == pytest.approx(R * st["spin_rate"], rel=1e-15)
    assert scene.v0[Y] == 0.0
    assert scene.robot.model.gravity.linear[2] == pytest.approx(-G)


@pytest.mark.parametrize("energy", [False, True], ids=["velocity_correction", "energy_rescaling"])
def test_steady_circle(scene, energy):
    """Acceptance: lean constant to 1e-8 over 10 s with RK4 h = 1e-3; the centre on the circle
    of the steady-motion radius; energy drift <= 1e-9 relative (with and without rescaling)."""
    tr = scene.run(integrator="rk4", dt=1e-3, T=10.0, stabilizer="velocity_correction", energy=energy)
    assert tr.status == "ok", tr.message
    lean0, rate = scene.q0[PHI], scene.v0[PSI]
    st = references.rolling_disk_steady_circle(R, lean0, rate, G)
    assert np.max(np.abs(tr.q[:, PHI] - lean0)) <= 1e-8
    assert np.max(np.abs(tr.v[:, PSI] - rate)) <= 1e-8
    assert np.max(np.abs(tr.v[:, THETA] - st["spin_rate"])) <= 1e-8
    # circle centre: the contact point's path turns about (x0, y0) + (r θ̇ / ψ̇) (-sin ψ0, cos ψ0)
    q0 = scene.q0
    o = np.array([q0[X], q0[Y]]) + R * st["spin_rate"] / rate * np.array([-math.sin(q0[PSI]), math.cos(q0[PSI])])
    C = np.array([centre(q) for q in tr.q[::50]])
    assert np.max(np.abs(np.hypot(C[:, 0] - o[0], C[:, 1] - o[1]) - st["centre_radius"])) <= 1e-8
    assert np.max(np.abs(C[:, 2] - st["height"])) <= 1e-9
    assert tr.t[-1] * abs(rate) > 2 * math.pi      # more than one lap
    H = tr.energy
    assert np.max(np.abs(H - H[0])) / abs(H[0]) <= 1e-9
    assert np.max(tr.constraint_residual) <= 1e-14


@pytest.mark.parametrize("factor", [0.9, 0.97, 1.03, 1.1])
def test_upright_rolling_matches_linear_stability(factor):
    """Straight upright rolling at spin Ω nudged by a lean rate ε = 1e-6: the lean follows
    (ε/μ) sin μt above Ω_c = √(g/(3r)), (ε/μ) sinh μt below it."""
    scene = load_scene(DEMOS / "rolling_disk_upright_fast.toml")
    omega = factor * references.rolling_disk_upright(R, 1.0, G)["critical_spin_rate"]
    eps = 1e-6
    v0 = np.array([R * omega, 0.0, 0.0, eps, omega])
    tr = simulate(scene.system(), np.zeros(5), v0, T=3.0, dt=2e-3, integrator="rk4")
    assert tr.status == "ok", tr.message
    lin = references.rolling_disk_upright_lean(tr.t, R, omega, eps, G)
    scale = np.max(np.abs(lin))
    assert np.max(np.abs(tr.q[:, PHI] - lin)) <= 1e-5 * scale
    assert references.rolling_disk_upright(R, omega, G)["stable"] == (factor > 1)


@pytest.mark.parametrize("kind", ["fast", "slow"])
def test_upright_threshold_seen_on_both_sides(kind):
    """The demo scenes at 1.1 and 0.9 Ω_c (ε = 0.01 rad/s): above, the lean stays at the linear
    amplitude ε/μ; below, the disk falls to a large lean. Energy is conserved in both."""
    scene = load_scene(DEMOS / f"rolling_disk_upright_{kind}.toml")
    omega, eps = scene.v0[THETA], scene.v0[PHI]
    up = references.rolling_disk_upright(R, omega, G)
    assert omega == pytest.approx((1.1 if kind == "fast" else 0.9) * up["critical_spin_rate"], rel=1e-15)
    assert scene.v0[X] == pytest.approx(R * omega, rel=1e-15)
    assert up["critical_speed"] == pytest.approx(math.sqrt(G * R / 3), rel=1e-15)
    tr = scene.run()
    assert tr.status == "ok", tr.message
    lean = np.max(np.abs(tr.q[:, PHI]))
    if kind == "fast":
        assert up["stable"]
        assert 0.95 * eps / up["rate"] <= lean <= 1.05 * eps / up["rate"]
    else:
        assert not up["stable"]
        assert lean >= 0.3
    H = tr.energy
    assert np.max(np.abs(H - H[0])) / abs(H[0]) <= 1e-9


@pytest.mark.parametrize("target", ["rolling_disk", str(TOML)])
def test_scene_runs_from_cli(target, tmp_path):
    rc = cli.main(["run", target, "--T", "0.2", "--quiet", "--out", str(tmp_path)])
    assert rc == 0
    assert (tmp_path / "trajectory.npz").is_file()


# --- the same coin as a free body: free-flyer root, rolling contact with its normal row -----
def free_coin(carrier_mass, carrier_inertia, r=0.3, m=1.0):
    """A thin coin on a free-flyer root: the root body is a small isotropic carrier at the
    coin's centre (its axial rotation is then decoupled), the coin spins on it about y."""
    from conftest import CodeRobot
    model = pin.Model()
    model.name = "free_coin"
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(root, pin.Inertia(carrier_mass, np.zeros(3), carrier_inertia * np.eye(3)),
                            pin.SE3.Identity())
    w = model.addJoint(root, pin.JointModelRY(), pin.SE3.Identity(), "spin")
    model.appendBodyToJoint(w, pin.Inertia(m, np.zeros(3), np.diag([m * r * r / 4, m * r * r / 2, m * r * r / 4])),
                            pin.SE3.Identity())
    return CodeRobot(model, "freeflyer")


def free_coin_state(lean, heading_rate, spin_rate, lean_rate=0.0, r=0.3):
    """q, v of the free coin rolling at heading 0: centre r up the tilted axis, the material
    contact point at rest, ω = ψ̇ e_z + φ̇ e_x (carrier) + θ̇ axle (coin)."""
    R = pin.rpy.rpyToMatrix(lean, 0.0, 0.0)
    ez, ey = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    w_carrier = heading_rate * ez + lean_rate * np.array([1.0, 0.0, 0.0])
    v_centre = np.cross(w_carrier + spin_rate * R @ ey, r * R @ ez)
    q = np.concatenate([r * R @ ez, pin.Quaternion(R).coeffs(), [0.0]])
    return q, np.concatenate([R.T @ v_centre, R.T @ w_carrier, [spin_rate]])


def coin_lean(q):
    return np.array([math.asin((pin.Quaternion(x[3:7]).toRotationMatrix() @ [0.0, 1.0, 0.0])[2]) for x in q])


def test_free_coin_converges_to_the_steady_circle_as_its_carrier_vanishes(kernel):
    """Held up by the normal row alone (no joint keeps it on the ground), the free coin must
    roll the steady circle of the reduced equations (references.rolling_disk_steady_circle):
    lean constant and back at its start after one turn, up to the carrier, whose effect must
    shrink in proportion to it."""
    lean, W = 0.3, -1.0
    ref = references.rolling_disk_steady_circle(0.3, lean, W)
    q0, v0 = free_coin_state(lean, W, ref["spin_rate"])
    period = 2 * math.pi / abs(W)
    dev = []
    for carrier in (1e-3, 1e-4):
        robot = free_coin(carrier, 0.1 * carrier)
        system = ConstrainedSystem(robot, [RollingContact(robot, "spin", 0.3)], kernel=kernel)
        assert system.m == 3
        traj = simulate(system, q0, v0, T=period, dt=1e-3, integrator="rk4", save_every=10)
        assert traj.status == "ok" and traj.constraint_residual.max() <= 1e-14
        assert traj.energy_error.max() <= 1e-11
        z = [system.contact_heights(t, q)[0] for t, q in zip(traj.t, traj.q)]
        assert np.abs(z).max() <= 1e-14
        dev.append((np.abs(coin_lean(traj.q) - lean).max(), np.abs(traj.q[-1, :3] - q0[:3]).max()))
    (lean_a, end_a), (lean_b, end_b) = dev
    assert lean_b <= 1e-5 and end_b <= 1e-3
    assert 8 < lean_a / lean_b < 12 and 8 < end_a / end_b < 12      # proportional to the carrier


@pytest.mark.parametrize("integrator,dt,free_drift", [("ab3", 2e-3, 1e-8), ("rk4", 2e-3, 1e-12),
                                                      ("scipy:DOP853", 0.05, 1e-12)])
def test_a_wobbling_free_coins_contact_height_is_held(kernel, integrator, dt, free_drift):
    """With a lean rate the contact geometry changes every step: the normal row alone lets the
    height drift with the integration error; the velocity correction's position step (on by
    default) holds it at round-off without changing the motion beyond that error."""
    from pin_nh.stabilizers import VelocityCorrection
    ref = references.rolling_disk_steady_circle(0.3, 0.3, -1.0)
    q0, v0 = free_coin_state(0.3, -1.0, ref["spin_rate"], lean_rate=0.5)
    robot = free_coin(1e-4, 1e-5)
    system = ConstrainedSystem(robot, [RollingContact(robot, "spin", 0.3)], kernel=kernel)
    out = {}
    for hold in (True, False):
        traj = simulate(system, q0, v0, T=3.0, dt=dt, integrator=integrator, save_every=5 if dt < 0.01 else 1,
                        stabilizer=lambda integ: VelocityCorrection(integ, hold_positions=hold))
        assert traj.status == "ok"
        z = np.abs([system.contact_heights(t, q)[0] for t, q in zip(traj.t, traj.q)]).max()
        out[hold] = (z, coin_lean(traj.q), traj.summary["counters"])
    assert out[True][0] <= 1e-14 < free_drift < out[False][0]
    assert np.ptp(out[True][1]) > 0.1                                 # it does wobble
    assert np.abs(out[True][1] - out[False][1]).max() <= 1e-5
    assert out[True][2]["position_corrections"] > 0 and "position_corrections" not in out[False][2]
