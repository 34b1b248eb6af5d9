"""Constraint layer: B against the paper's literal matrix, drift against finite differences, redundancy."""
import math

import numpy as np
import pinocchio as pin
import pytest

from conftest import coaxial_base_model, tilted_wheel_model
from pin_nh import ConstrainedSystem, Robot, RollingContact, SkateContact, VelocityConstraint, simulate
from pin_nh.errors import ConstraintError, ModelError


def paper_B(qs, t):
    """The paper's B for q = [x y θ φ] (its own coordinate order)."""
    phi = qs[3]
    return [[1.0, 0.0, -math.cos(phi), 0.0], [0.0, 1.0, -math.sin(phi), 0.0]]


def heading_rotation(phi):
    return np.array([[math.cos(phi), math.sin(phi)], [-math.sin(phi), math.cos(phi)]])


def test_wheel_mass_matrix_is_identity(rng):
    robot = Robot("builtin:rolling_wheel")
    for _ in range(5):
        q = rng.uniform(-3, 3, 4)
        M = pin.crba(robot.model, robot.data, q)
        assert np.array_equal(np.triu(M) + np.triu(M, 1).T, np.eye(4))


def test_rolling_contact_gives_the_papers_B(rng):
    robot = Robot("builtin:rolling_wheel")
    rolling = ConstrainedSystem(robot, [RollingContact(robot, "theta", 1.0)])
    literal = ConstrainedSystem(robot, [VelocityConstraint(robot, paper_B, joints=["x", "y", "theta", "phi"])])
    for _ in range(10):
        q = rng.uniform(-4, 4, 4)
        B1 = rolling.evaluate(0.0, q)[0].copy()
        B2 = literal.evaluate(0.0, q)[0].copy()
        # the rolling rows are the paper's world-axis rows turned into the wheel's forward and
        # lateral directions: B_rolling = T(φ) B_paper, T a rotation (same residual norm)
        phi = q[2]
        T = heading_rotation(phi)
        np.testing.assert_allclose(B1, T @ B2, atol=1e-15)
        # and the paper's formula itself, in Pinocchio's column order (x, y, phi, theta)
        np.testing.assert_allclose(T.T @ B1, [[1, 0, 0, -math.cos(phi)], [0, 1, 0, -math.sin(phi)]], atol=1e-15)


def _fd_check(system, t, q, v, eps=1e-5):
    """Compare B a + drift with d/ds [B(q(s)) v(s) + c(q(s), t + s)] for q(s) = q ⊕ s v, v(s) = v + s a."""
    a, _ = system.rhs(t, q, v)
    B, c, drift = system.evaluate(t, q, v, drift=True)
    analytic = B @ a + drift
    model = system.model

    def g(s):
        qs = pin.integrate(model, q, s * v)
        vs = v + s * a
        Bs, cs = system.evaluate(t + s, qs)
        return Bs @ vs + cs

    fd = (g(eps) - g(-eps)) / (2 * eps)
    return analytic, fd


@pytest.mark.parametrize("normal", [False, True], ids=["two_rows", "with_normal_row"])
def test_rolling_drift_matches_finite_difference_on_a_tilted_turning_wheel(kernel, normal):
    robot = tilted_wheel_model()
    system = ConstrainedSystem(robot, [RollingContact(robot, "wheel", 0.3, normal=normal)], kernel=kernel)
    assert system.m == (3 if normal else 2)
    q0 = pin.neutral(robot.model)
    R = pin.rpy.rpyToMatrix(0.35, 0.2, 0.7)                    # lean, pitch, heading
    q0[3:7] = pin.Quaternion(R).coeffs()
    con = system.constraints[0]
    pin.forwardKinematics(robot.model, robot.data, q0)
    q0[2] -= con.point(robot.model, robot.data)[2]             # put the contact on z = 0
    v0 = np.array([0.4, -0.2, 0.1, 0.8, -0.5, 1.3, 6.0])       # body twist + wheel spin
    traj = simulate(system, q0, v0, T=0.2, dt=0.01, integrator="rk4", stabilizer="velocity_correction")
    worst = 0.0
    for q, v in zip(traj.q[::5], traj.v[::5]):
        analytic, fd = _fd_check(system, 0.0, q, v)
        worst = max(worst, np.abs(analytic - fd).max() / (1 + np.abs(fd).max()))
    assert worst < 1e-7
    # the drift is not the material-point acceleration: dropping ω × ṡ must be detectably wrong
    q, v = traj.q[-1], traj.v[-1]
    B, c, drift = system.evaluate(0.0, q, v, drift=True)
    acc = pin.getClassicalAcceleration(robot.model, system.data, con.jid, pin.LOCAL_WORLD_ALIGNED)
    w = pin.getVelocity(robot.model, system.data, con.jid, pin.LOCAL_WORLD_ALIGNED).angular
    s = con.point(robot.model, system.data) - system.data.oMi[con.jid].translation
    material = (acc.linear + np.cross(acc.angular, s) + np.cross(w, np.cross(w, s)))[:2]
    assert np.abs(material - drift[:2]).max() > 1e-3


def _tilted_fork_state(system, rng, rpy):
    robot = system.robot
    q = pin.neutral(robot.model)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*rpy)).coeffs()
    q[7] = 0.4                                           # wheel angle (RY: one coordinate)
    pin.forwardKinematics(robot.model, robot.data, q)
    q[2] -= system.constraints[0].point(robot.model, robot.data)[2]
    return q, rng.normal(size=robot.nv)                  # any velocity: B v need not vanish


@pytest.mark.parametrize("rpy", [(0.35, 0.2, 0.7), (0.0, 0.0, 1.1), (-0.6, 0.3, -2.0)],
                         ids=["leaning", "upright", "leaning_other_way"])
def test_rolling_rows_are_the_contact_points_velocity_and_the_normal_row_the_heights_rate(rng, kernel, rpy):
    """Independently of the formulas of B: the rows times v are the velocity of the wheel's
    material point at the contact point, along t₁, t₂ and e_z (finite difference of that
    point carried by the wheel along q ⊕ s v), and the normal row is d/ds of the height of the
    geometric contact point (the rim's lowest point), which moves over the wheel. The drift is
    checked at the same states, where B v ≠ 0 (so the ṫᵢ terms count)."""
    robot = tilted_wheel_model()
    system = ConstrainedSystem(robot, [RollingContact(robot, "wheel", 0.3, normal=True)], kernel=kernel)
    con, model = system.constraints[0], robot.model
    data = model.createData()
    for _ in range(3):
        q, v = _tilted_fork_state(system, rng, rpy)
        B = system.evaluate(0.0, q)[0].copy()
        pin.forwardKinematics(model, data, q)
        p = con.point(model, data)
        local = data.oMi[con.jid].actInv(p)
        a = data.oMi[con.jid].rotation @ con.axle
        t2 = np.array([a[0], a[1], 0.0]) / math.hypot(a[0], a[1])
        T = np.array([[t2[1], -t2[0], 0.0], t2, [0.0, 0.0, 1.0]])
        eps = 1e-6

        def material(s):
            pin.forwardKinematics(model, data, pin.integrate(model, q, s * v))
            return data.oMi[con.jid].act(local)

        def height(s):
            pin.forwardKinematics(model, data, pin.integrate(model, q, s * v))
            return con.point(model, data)[2]

        vp = (material(eps) - material(-eps)) / (2 * eps)
        np.testing.assert_allclose(B @ v, T @ vp, rtol=1e-8, atol=1e-8)
        assert B[2] @ v == pytest.approx((height(eps) - height(-eps)) / (2 * eps), rel=1e-7, abs=1e-8)
        analytic, fd = _fd_check(system, 0.0, q, v)
        np.testing.assert_allclose(analytic, fd, rtol=1e-7, atol=1e-7)


def test_skate_drift_matches_finite_difference_with_a_tilted_blade(rng, kernel):
    robot = tilted_wheel_model()
    blade = robot.model.addFrame(pin.Frame("blade", 1, 0, pin.SE3(pin.rpy.rpyToMatrix(0.2, 0.1, 0.5),
                                                                  np.array([0.2, -0.1, 0.05])), pin.FrameType.OP_FRAME))
    robot.data = robot.model.createData()
    system = ConstrainedSystem(robot, [SkateContact(robot, "blade", [1.0, 0.3, 0.2])], kernel=kernel)
    for _ in range(5):
        q = pin.integrate(robot.model, pin.neutral(robot.model), rng.uniform(-1, 1, 7))   # seeded
        v = rng.normal(size=7)
        analytic, fd = _fd_check(system, 0.0, q, v)
        np.testing.assert_allclose(analytic, fd, rtol=1e-7, atol=1e-7)


def test_rheonomic_skate_drift_includes_the_moving_ground(rng):
    robot = tilted_wheel_model()
    robot.model.addFrame(pin.Frame("runner", 1, 0, pin.SE3(np.eye(3), np.array([0.1, 0.0, -0.2])), pin.FrameType.OP_FRAME))
    robot.data = robot.model.createData()
    system = ConstrainedSystem(robot, [SkateContact(robot, "runner", [1.0, 0.0, 0.0],
                                                    ground_velocity=lambda t: (0.3 * math.sin(2 * t), 0.5, 0.0))])
    assert system.rheonomic
    q = pin.integrate(robot.model, pin.neutral(robot.model), rng.uniform(-1, 1, 7))     # seeded
    v = rng.normal(size=7)
    analytic, fd = _fd_check(system, 0.7, q, v)
    np.testing.assert_allclose(analytic, fd, rtol=1e-7, atol=1e-7)


def test_user_constraint_drift_by_finite_differences_matches_closed_form(rng):
    robot = Robot("builtin:rolling_wheel")
    def drift(qs, vs, t):
        phi, thd, phd = qs[3], vs[2], vs[3]
        return [math.sin(phi) * phd * thd, -math.cos(phi) * phd * thd]
    fd_sys = ConstrainedSystem(robot, [VelocityConstraint(robot, paper_B, joints=["x", "y", "theta", "phi"])])
    cf_sys = ConstrainedSystem(robot, [VelocityConstraint(robot, paper_B, drift=drift, joints=["x", "y", "theta", "phi"])])
    roll = ConstrainedSystem(robot, [RollingContact(robot, "theta", 1.0)])
    for _ in range(5):
        q, v = rng.uniform(-3, 3, 4), rng.normal(size=4)
        d1 = fd_sys.evaluate(0.0, q, v, drift=True)[2].copy()
        B2, _, d2 = (x.copy() for x in cf_sys.evaluate(0.0, q, v, drift=True))
        d3 = roll.evaluate(0.0, q, v, drift=True)[2].copy()
        np.testing.assert_allclose(d1, d2, atol=1e-8)
        # rolling rows = T(φ) × paper rows, so their drift is T d + Ṫ (B v)
        phi, phid = q[2], v[2]
        Tdot = phid * np.array([[-math.sin(phi), math.cos(phi)], [-math.cos(phi), -math.sin(phi)]])
        np.testing.assert_allclose(d3, heading_rotation(phi) @ d2 + Tdot @ (B2 @ v), atol=1e-13)


def test_coaxial_wheels_rank_deficient_B(kernel):
    robot = coaxial_base_model()
    cons = [RollingContact(robot, "left", 0.1), RollingContact(robot, "right", 0.1)]
    tau = np.zeros(robot.nv)
    tau[3], tau[4] = 0.3, -0.1
    system = ConstrainedSystem(robot, cons, forces=lambda t, q, v: tau, kernel=kernel)
    q0 = pin.neutral(robot.model)
    v0 = np.array([0.5, 0.0, 0.2, 0.0, 0.0])
    traj = simulate(system, q0, v0, T=2.0, dt=0.005, integrator="rk4", stabilizer="velocity_correction")
    assert traj.status == "ok"
    assert traj.summary["constraint_rows"] == 4 and traj.summary["constraint_rank"] == 3
    assert np.isfinite(traj.q).all() and np.isfinite(traj.v).all()
    assert traj.constraint_residual[1:].max() <= 1e-13
    lam = system.multipliers(traj.t[-1], traj.q[-1], traj.v[-1])
    assert np.isfinite(lam).all()
    # coaxial wheels: the lateral rows are identical (rows 1 and 3), at every heading
    B, _ = system.evaluate(traj.t[-1], traj.q[-1])
    np.testing.assert_allclose(B[1], B[3], atol=1e-15)
    assert system.rows is not None and len(system.rows) == 3
    # minimum norm: λ has no component in the null space of Bᵀ (the redundant combination),
    # so the side force is shared equally
    assert abs(lam[1] - lam[3]) <= 1e-9 * (1 + np.abs(lam).max())
    U, sv, _ = np.linalg.svd(B)
    assert sv[-1] < 1e-12 * sv[0]                 # one redundant combination of rows
    null = U[:, -1]
    assert abs(null @ lam) <= 1e-9 * (1 + np.linalg.norm(lam))
    # and it reproduces the generalized constraint force of the kept rows
    Bk = B[system.rows]
    np.testing.assert_allclose(B.T @ lam, Bk.T @ system.lam, atol=1e-9)


def test_flat_wheel_is_reported_not_nan(kernel):
    robot = tilted_wheel_model()
    system = ConstrainedSystem(robot, [RollingContact(robot, "wheel", 0.3)], kernel=kernel)
    q = pin.neutral(robot.model)
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(math.pi / 2, 0, 0)).coeffs()   # axle vertical
    with pytest.raises(ConstraintError, match="flat"):
        system.evaluate(0.0, q)


def test_bad_radius_and_names():
    robot = Robot("builtin:rolling_wheel")
    with pytest.raises(ModelError, match="radius"):
        RollingContact(robot, "theta", -1.0)
    with pytest.raises(ModelError, match="theta"):
        RollingContact(robot, "thetta", 1.0)
    with pytest.raises(ModelError, match="revolute"):
        RollingContact(robot, "x", 1.0)


def test_systems_sharing_constraint_objects_do_not_share_their_geometry(kernel):
    from pin_nh import get_scene
    scene = get_scene("rolling_disk")
    s1, s2 = scene.system(kernel=kernel), scene.system(kernel=kernel)
    ref = scene.system(kernel=kernel)
    q1, v1 = scene.q0, scene.v0
    q2 = q1.copy()
    q2[3] += 0.4                                         # another lean
    s1.project(0.0, q1, v1)
    s2.residual(0.0, q2, v1)                             # fills the other system at another q
    a1, _ = s1.rhs(0.0, q1, v1)                          # reuses s1's kinematics of q1
    a_ref, _ = ref.rhs(0.0, q1.copy(), v1)
    np.testing.assert_allclose(a1, a_ref, atol=1e-12)


def test_projection_on_a_fresh_system_handles_redundant_rows(kernel):
    from pin_nh import get_scene
    scene = get_scene("diff_drive")
    system = scene.system(kernel=kernel)                              # no rhs or row selection yet
    v = scene.v0 + np.linspace(0.1, 0.7, scene.robot.nv)
    v_new = system.project(0.0, scene.q0, v)
    assert system.rank == 5 and system.m == 6
    assert system.residual(0.0, scene.q0, v_new) <= 1e-14
