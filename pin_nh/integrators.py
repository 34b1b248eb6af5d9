"""Time integrators on the configuration Lie group, with explicit state.

An integrator knows only a right-hand side ``fun(t, q, v) -> (a, power)``: the acceleration
and the power of the non-conservative forces, whose integral W (the work) is carried along
with the state so that energy can be checked against H0 + W. Stabilizers wrap integrators
(:mod:`pin_nh.stabilizers`); an integrator never knows about constraints.

Shape (as in diffrax): ``s = integrator.init(fun, state, h, space)`` then
``integrator.step(s)`` repeatedly; the current :class:`State` is ``s.state``. A stabilizer that
changes the velocity calls ``integrator.set_velocity(s, v)``. Counters as in scipy's
``OdeSolver``: ``s.nstep`` steps, ``s.nfev`` right-hand-side evaluations.

Configurations move with ``pin.integrate`` only (nq may differ from nv). On a non-abelian
group (planar or free-flyer root) stage velocities are mapped into the chart
u ↦ q_n ⊕ u at the step's start, u̇ = J_r(u)⁻¹ v, with ``pin.dDifference`` (the
Runge-Kutta-Munthe-Kaas construction), so Runge-Kutta and Adams methods keep their order.

Which stabilizers apply (all of them to every integrator here):

* ``none``/``baumgarte`` act through the right-hand side;
* velocity correction and energy rescaling change ``v`` after each accepted step. For
  Runge-Kutta methods nothing else is kept. AB3's history holds f evaluated at the corrected
  states (each step evaluates f at its start, after the previous correction); past values
  are not rewritten. scipy's solvers keep f(y) for FSAL and Radau's Newton start: after a
  change of y the adapter re-evaluates f (one extra evaluation per corrected step) and drops
  Radau's dense-output predictor.
"""
from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import scipy.integrate

from .errors import InputError, did_you_mean
from .vec3 import cross


@dataclass
class State:
    """Time, configuration (nq), velocity (nv) and accumulated work W."""

    t: float
    q: np.ndarray
    v: np.ndarray
    w: float = 0.0

    def copy(self):
        return State(self.t, self.q.copy(), self.v.copy(), self.w)


def _se3_coefficients(th):
    """(1 - cos θ)/θ², (θ - sin θ)/θ³ and sin(θ/2)/θ without cancellation (series below 0.1,
    where their next terms are below 3e-18; above it (θ - sin θ)/θ³ loses at most ~1e-15)."""
    if th < 0.1:
        t2 = th * th
        return (0.5 + t2 * (-1.0 / 24.0 + t2 * (1.0 / 720.0 + t2 * (-1.0 / 40320.0 + t2 / 3628800.0)))), \
            (1.0 / 6.0 + t2 * (-1.0 / 120.0 + t2 * (1.0 / 5040.0 + t2 * (-1.0 / 362880.0 + t2 / 39916800.0)))), \
            (0.5 + t2 * (-1.0 / 48.0 + t2 * (1.0 / 3840.0 + t2 * (-1.0 / 645120.0 + t2 / 185794560.0))))
    h = math.sin(0.5 * th)
    return 2.0 * h * h / (th * th), (th - math.sin(th)) / th ** 3, h / th


class Space:
    """How configurations move: ``pin.integrate`` and the chart map of stage velocities.

    Planar and free-flyer joints are moved by SE(2) and SE(3) exponentials of our own:
    Pinocchio 4.1's lose the sideways part of a step when the turn per step is small (planar:
    relative error ~1e-16/φ², and at φ = 1e-8 rad the sideways displacement is lost altogether;
    free flyer: up to 1e-9 relative at turns of 1e-4..1e-3 rad), which a wheeled base driving
    almost straight hits at every step. Here (1 - cos φ)/φ = 2 sin²(φ/2)/φ has no cancellation,
    and the SE(3) coefficients switch to their series at small angles.
    """

    def __init__(self, model, vector_space: bool):
        self.model = model
        self.vector_space = vector_space
        self.planar = [(j.idx_q, j.idx_v) for j in model.joints[1:] if j.shortname() == "JointModelPlanar"]
        self.free = [(j.idx_q, j.idx_v) for j in model.joints[1:] if j.shortname() == "JointModelFreeFlyer"]
        # joints whose block of dDifference is the identity (one-dof revolute, continuous and
        # prismatic joints, translations): with only those besides planar and free-flyer joints
        # the chart map needs no call to Pinocchio
        self._identity_rest = all(
            j.shortname() in ("JointModelPlanar", "JointModelFreeFlyer", "JointModelTranslation")
            or (j.nv == 1 and j.shortname().startswith(("JointModelR", "JointModelP")))
            for j in model.joints[1:])

    def advance(self, q, dq):
        out = pin.integrate(self.model, q, dq)
        for iq, iv in self.free:
            out[iq:iq + 7] = self._free_step(q[iq:iq + 7], dq[iv:iv + 6])
        if not self.planar:
            return out
        for iq, iv in self.planar:
            x, y, c, s = q[iq:iq + 4].tolist()
            vx, vy, phi = dq[iv:iv + 3].tolist()
            if phi == 0.0:
                sx, sy = vx, vy
            else:
                a, b = math.sin(phi) / phi, 2.0 * math.sin(0.5 * phi) ** 2 / phi
                sx, sy = a * vx - b * vy, b * vx + a * vy
            cp, sp = math.cos(phi), math.sin(phi)
            c2, s2 = c * cp - s * sp, s * cp + c * sp
            nrm = math.hypot(c2, s2)
            out[iq:iq + 4] = (x + c * sx - s * sy, y + s * sx + c * sy, c2 / nrm, s2 / nrm)
        return out

    @staticmethod
    def _free_step(q, dq):
        """q ∘ exp(v, ω) for a free flyer: p + R (v + b ω × v + c ω × (ω × v)), quat ⊗ exp(ω)."""
        x, y, z, qx, qy, qz, qw = q.tolist()
        vx, vy, vz, wx, wy, wz = dq.tolist()
        th = math.sqrt(wx * wx + wy * wy + wz * wz)
        b, c, s = _se3_coefficients(th)
        cx, cy, cz = wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx            # ω × v
        dx, dy, dz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx            # ω × (ω × v)
        tx, ty, tz = vx + b * cx + c * dx, vy + b * cy + c * dy, vz + b * cz + c * dz
        # R t with R from the unit quaternion (x, y, z, w): t + 2 w (u × t) + 2 u × (u × t)
        ux, uy, uz = qy * tz - qz * ty, qz * tx - qx * tz, qx * ty - qy * tx
        rx = tx + 2.0 * (qw * ux + qy * uz - qz * uy)
        ry = ty + 2.0 * (qw * uy + qz * ux - qx * uz)
        rz = tz + 2.0 * (qw * uz + qx * uy - qy * ux)
        ex, ey, ez, ew = s * wx, s * wy, s * wz, math.cos(0.5 * th)
        nx = qw * ex + qx * ew + qy * ez - qz * ey
        ny = qw * ey - qx * ez + qy * ew + qz * ex
        nz = qw * ez + qx * ey - qy * ex + qz * ew
        nw = qw * ew - qx * ex - qy * ey - qz * ez
        n = math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
        if nx * qx + ny * qy + nz * qz + nw * qw < 0.0:    # the input's hemisphere, as Pinocchio keeps it
            n = -n
        return (x + rx, y + ry, z + rz, nx / n, ny / n, nz / n, nw / n)

    def chart_velocity(self, q_base, q, v):
        """u̇ for u = q ⊖ q_base given the velocity v at q (v itself on a vector space):
        u̇ = J_r(u)⁻¹ v, ``pin.dDifference``, with the blocks of planar joints, and of free flyers
        turning by less than 0.1 rad, of our own: Pinocchio 4.1's log and log Jacobian lose up to
        5e-9 (SE(2)) and 1e-8 (SE(3)) of a stage velocity at turns of 1e-4..1e-2 rad, the same
        cancellation as its exponentials."""
        if self.vector_space:
            return v
        full = None if self._identity_rest else pin.dDifference(self.model, q_base, q, pin.ArgumentPosition.ARG1) @ v
        out = v.copy() if full is None else full
        for iq, iv in self.planar:
            out[iv:iv + 3] = self._planar_chart_velocity(q_base[iq:iq + 4], q[iq:iq + 4], v[iv:iv + 3])
        for iq, iv in self.free:
            u = self._se3_log_small(q_base[iq:iq + 7], q[iq:iq + 7])
            if u is not None:
                out[iv:iv + 6] = self._se3_chart_velocity(u, v[iv:iv + 6])
            else:                                  # large turns: Pinocchio's is accurate there
                if full is None:
                    full = pin.dDifference(self.model, q_base, q, pin.ArgumentPosition.ARG1) @ v
                out[iv:iv + 6] = full[iv:iv + 6]
        return out

    @staticmethod
    def _se3_log_small(qb, q):
        """log(q_b⁻¹ q) of two free-flyer configurations when it turns by less than 0.1 rad
        (else None): φ from the relative quaternion, ρ = V(φ)⁻¹ R_bᵀ (p - p_b) by the series
        V⁻¹ = I - ½ φ× + φ×²/12 - φ×⁴/720 + φ×⁶/30240 - φ×⁸/1209600 (next term below 3e-18;
        Pinocchio 4.1's log6 cancels there)."""
        bx, by, bz, bw = qb[3:7].tolist()
        x, y, z, w = q[3:7].tolist()
        # q_b⁻¹ ⊗ q, q_b⁻¹ = (-b, b_w)
        rx = bw * x - bx * w - (by * z - bz * y)
        ry = bw * y - by * w - (bz * x - bx * z)
        rz = bw * z - bz * w - (bx * y - by * x)
        rw = bw * w + bx * x + by * y + bz * z
        if rw < 0.0:
            rx, ry, rz, rw = -rx, -ry, -rz, -rw
        sn = math.sqrt(rx * rx + ry * ry + rz * rz)
        th = 2.0 * math.atan2(sn, rw)
        if th >= 0.1:
            return None
        k = th / sn if sn > 0.0 else 2.0
        phi = (k * rx, k * ry, k * rz)
        # R_bᵀ d = d - 2 w_b (b × d) + 2 b × (b × d)  (rotation by the conjugate quaternion)
        d = (q[0] - qb[0], q[1] - qb[1], q[2] - qb[2])
        c = cross((bx, by, bz), d)
        cc = cross((bx, by, bz), c)
        p = tuple(d[i] - 2.0 * bw * c[i] + 2.0 * cc[i] for i in range(3))
        t1 = cross(phi, p)
        t2 = cross(phi, t1)
        t4 = cross(phi, cross(phi, t2))
        t6 = cross(phi, cross(phi, t4))
        t8 = cross(phi, cross(phi, t6))
        rho = [p[i] - 0.5 * t1[i] + t2[i] / 12.0 - t4[i] / 720.0 + t6[i] / 30240.0 - t8[i] / 1209600.0
               for i in range(3)]
        return rho, phi

    # Bernoulli numbers B_n / n!: J_r(ξ)⁻¹ = Σ B_n/n! (-ad_ξ)ⁿ = I + ½ ad_ξ + ad_ξ²/12 - ad_ξ⁴/720 + ...
    _JR_INV = (0.5, 1.0 / 12.0, 0.0, -1.0 / 720.0, 0.0, 1.0 / 30240.0, 0.0, -1.0 / 1209600.0, 0.0,
               1.0 / 47900160.0)

    @classmethod
    def _se3_chart_velocity(cls, u, v):
        """J_r(u)⁻¹ v on SE(3) by its series in ad_u (ad_(ρ, φ) (a, b) = (φ × a + ρ × b, φ × b)),
        for the turns |φ| < 0.1 where Pinocchio 4.1's Jlog6 loses up to 1e-8 of it (at 1e-3) and
        the first term left out is below 1e-18."""
        (r0, r1, r2), (p0, p1, p2) = u
        a0, a1, a2, b0, b1, b2 = v.tolist()
        out = [a0, a1, a2, b0, b1, b2]
        small = 1e-17 * (1.0 + max(map(abs, out)))
        for coef in cls._JR_INV:
            # (a, b) <- ad_u (a, b) = (φ × a + ρ × b, φ × b)
            a0, a1, a2, b0, b1, b2 = (p1 * a2 - p2 * a1 + r1 * b2 - r2 * b1, p2 * a0 - p0 * a2 + r2 * b0 - r0 * b2,
                                      p0 * a1 - p1 * a0 + r0 * b1 - r1 * b0,
                                      p1 * b2 - p2 * b1, p2 * b0 - p0 * b2, p0 * b1 - p1 * b0)
            if coef:
                out[0] += coef * a0
                out[1] += coef * a1
                out[2] += coef * a2
                out[3] += coef * b0
                out[4] += coef * b1
                out[5] += coef * b2
            if max(abs(a0), abs(a1), abs(a2), abs(b0), abs(b1), abs(b2)) <= small:
                break   # the rest is smaller still (coefficients ≤ 1/12)
        return np.array(out)

    @staticmethod
    def _planar_chart_velocity(qb, q, v):
        """J_r(u)⁻¹ v on SE(2) for u = (ρ, θ) = log(q_b⁻¹ q). With a = sin θ/θ, b = (1 - cos θ)/θ:
        exp(u) = (R(θ), V ρ), V = [[a, -b], [b, a]], and J_r = [[a, b, c₁], [-b, a, c₂], [0, 0, 1]],
        c₁ = ρ₁ (θ - sin θ)/θ² - ρ₂ (1 - cos θ)/θ², c₂ = ρ₁ (1 - cos θ)/θ² + ρ₂ (θ - sin θ)/θ²."""
        xb, yb, cb, sb = qb.tolist()
        x, y, c, s = q.tolist()
        th = math.atan2(cb * s - sb * c, cb * c + sb * s)
        px, py = cb * (x - xb) + sb * (y - yb), cb * (y - yb) - sb * (x - xb)
        k2, k3, _ = _se3_coefficients(abs(th))             # (1 - cos θ)/θ², (θ - sin θ)/θ³
        a, b = 1.0 - th * th * k3, th * k2
        d = a * a + b * b
        r1, r2 = (a * px + b * py) / d, (a * py - b * px) / d     # ρ = V⁻¹ p
        c1, c2 = th * k3 * r1 - k2 * r2, k2 * r1 + th * k3 * r2
        v1, v2, w = v.tolist()
        # [[a, b], [-b, a]]⁻¹ = [[a, -b], [b, a]] / d, then the last column
        e1, e2 = v1 - c1 * w, v2 - c2 * w
        return np.array([(a * e1 - b * e2) / d, (b * e1 + a * e2) / d, w])


@dataclass
class IntegratorState:
    state: State
    h: float
    fun: object
    space: Space
    nstep: int = 0
    nfev: int = 0
    extra: dict = field(default_factory=dict)
    t0: float = 0.0

    def advance_time(self):
        """Count the step and set t = t0 + n h (no round-off accumulated over the steps)."""
        self.nstep += 1
        self.state.t = self.t0 + self.nstep * self.h


class Integrator(abc.ABC):
    name = "integrator"
    order = 0
    fixed_step = True

    def init(self, fun, state: State, h: float, space: Space) -> IntegratorState:
        return IntegratorState(state.copy(), float(h), fun, space, t0=float(state.t))

    @abc.abstractmethod
    def step(self, s: IntegratorState) -> None:
        """Advance ``s`` by one step of size ``s.h``."""

    def set_velocity(self, s: IntegratorState, v) -> None:
        s.state.v = v

    def set_position(self, s: IntegratorState, q) -> None:
        s.state.q = q

    def final_step(self, s: IntegratorState, h: float, t_end: float) -> None:
        """One last, shorter step of size h that lands on t_end (T not a multiple of dt)."""
        h0 = s.h
        s.h = h
        try:
            self.step(s)
        finally:
            s.h = h0
        s.state.t = t_end

    def describe(self) -> str:
        return self.name


class ExplicitRungeKutta(Integrator):
    """Explicit Runge-Kutta method given by its Butcher tableau (class data A, b, c)."""

    A: tuple = ()
    b: tuple = ()
    c: tuple = ()

    def init(self, fun, state, h, space):
        s = super().init(fun, state, h, space)
        n, st = state.v.size, len(self.b)
        s.extra.update(Kq=np.zeros((st, n)), Ka=np.zeros((st, n)), Kp=np.zeros(st))
        return s

    def _stages(self, s, first=None):
        """Evaluate all stages; ``first`` may carry f at the step's start (a, power)."""
        x, h, fun, space = s.state, s.h, s.fun, s.space
        Kq, Ka, Kp = s.extra["Kq"], s.extra["Ka"], s.extra["Kp"]
        if first is None:
            first = fun(x.t, x.q, x.v)
            s.nfev += 1
        Kq[0] = x.v
        Ka[0], Kp[0] = first
        for i in range(1, len(self.b)):
            Ai = self.A[i]
            du = h * (Ai[:i] @ Kq[:i])
            qi = space.advance(x.q, du)
            vi = x.v + h * (Ai[:i] @ Ka[:i])
            Ka[i], Kp[i] = fun(x.t + self.c[i] * h, qi, vi)
            s.nfev += 1
            Kq[i] = space.chart_velocity(x.q, qi, vi)
        return Kq, Ka, Kp

    def step(self, s):
        Kq, Ka, Kp = self._stages(s)
        x, h, b = s.state, s.h, self._b
        x.q = s.space.advance(x.q, h * (b @ Kq))
        x.v = x.v + h * (b @ Ka)
        x.w = x.w + h * float(b @ Kp)
        s.advance_time()

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.b:
            n = len(cls.b)
            A = np.zeros((n, n))
            for i, row in enumerate(cls.A):
                A[i, :len(row)] = row
            cls.A = A
            cls._b = np.asarray(cls.b, dtype=float)
            cls.c = tuple(float(x) for x in cls.c)


class Euler(ExplicitRungeKutta):
    """Explicit (forward) Euler, order 1."""
    name, order = "euler", 1
    A, b, c = ((),), (1.0,), (0.0,)


class RK4(ExplicitRungeKutta):
    """The classical fourth-order Runge-Kutta method."""
    name, order = "rk4", 4
    A = ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0))
    b = (1 / 6, 1 / 3, 1 / 3, 1 / 6)
    c = (0.0, 0.5, 0.5, 1.0)


class SymplecticEuler(Integrator):
    """Semi-implicit (symplectic) Euler: v⁺ = v + h a(q, v), q⁺ = q ⊕ h v⁺. Order 1."""
    name, order = "symplectic_euler", 1

    def step(self, s):
        x, h = s.state, s.h
        a, p = s.fun(x.t, x.q, x.v)
        s.nfev += 1
        x.v = x.v + h * a
        x.q = s.space.advance(x.q, h * x.v)
        x.w = x.w + h * p
        s.advance_time()


class AB3(Integrator):
    """Third-order Adams-Bashforth, started with two RK4 steps (as in the paper's example).

    x_{n+1} = x_n + h (23 f_n - 16 f_{n-1} + 5 f_{n-2}) / 12. One evaluation per step once
    started. Its stability interval on the negative real axis is [-6/11, 0]: with Baumgarte
    (Eq. 3) the constraint error decays like e^{-γt} only while hγ < 6/11.
    The history is a ring of the last three f = (v, a) at the start of past steps, one row
    [v a] each, with their powers (and their q on a Lie group, where past velocities are
    mapped into the chart at q_n).
    """
    name, order = "ab3", 3
    _starter = RK4()

    def init(self, fun, state, h, space):
        s = super().init(fun, state, h, space)
        n = state.v.size
        s.extra["rk4"] = self._starter.init(fun, state, h, space)
        s.extra["F"], s.extra["P"] = np.zeros((3, 2 * n)), [0.0, 0.0, 0.0]
        s.extra["Q"] = [None, None, None]
        s.extra["h"] = h
        w = h * np.array([23.0, -16.0, 5.0]) / 12.0
        # weights by ring slot when the newest entry sits in slot k: slot k-j gets w[j]
        s.extra["W"] = [np.array([w[(k - i) % 3] for i in range(3)]) for k in range(3)]
        s.extra["Wp"] = [tuple(float(x) for x in wk) for wk in s.extra["W"]]
        return s

    def step(self, s):
        x, e = s.state, s.extra
        a, p = s.fun(x.t, x.q, x.v)
        s.nfev += 1
        k = s.nstep % 3
        F, P, n = e["F"], e["P"], x.v.size
        row = F[k]
        row[:n] = x.v
        row[n:] = a
        P[k] = p
        e["Q"][k] = x.q
        if s.nstep < 2 or s.h != e["h"]:
            r = e["rk4"]
            r.state, r.h = x, s.h
            before = r.nfev
            Kq, Ka, Kp = self._starter._stages(r, first=(a, p))
            s.nfev += r.nfev - before
            b, h = RK4._b, s.h
            x.q = s.space.advance(x.q, h * (b @ Kq))
            x.v = x.v + h * (b @ Ka)
            x.w = x.w + h * float(b @ Kp)
        else:
            w, space = e["W"][k], s.space
            inc = np.dot(w, F)               # [Σ w_j v_j, Σ w_j a_j]
            if space.vector_space:
                dq = inc[:n]
            else:
                Q = e["Q"]
                dq = w[k] * x.v
                for j in ((k - 1) % 3, (k - 2) % 3):
                    dq = dq + w[j] * space.chart_velocity(x.q, Q[j], F[j, :n])
            x.q = space.advance(x.q, dq)
            x.v = inc[n:]
            x.v += row[:n]
            w0, w1, w2 = e["Wp"][k]
            x.w += w0 * P[0] + w1 * P[1] + w2 * P[2]
        s.advance_time()


class ScipyIntegrator(Integrator):
    """One of scipy's ``solve_ivp`` methods (RK45, DOP853, Radau, ...), stepped one accepted
    step at a time. The state is y = [u, v, W] with q = q_b ⊕ u in a chart at q_b (re-based
    when |u| > 0.5 on a Lie group). ``h`` is the largest step allowed (``max_step``)."""
    fixed_step = False
    # BDF and LSODA keep their own history of y (BDF's difference array, LSODA's Fortran state),
    # which a velocity correction or a re-based chart between steps would not reach
    METHODS = ("RK45", "RK23", "DOP853", "Radau")

    def __init__(self, method="DOP853", rtol=1e-8, atol=1e-10):
        if method in ("BDF", "LSODA"):
            raise InputError(f"scipy method {method} keeps its own history of the state, which the velocity "
                             f"correction and the chart's re-basing change between steps; use one of "
                             f"{', '.join(self.METHODS)} (Radau for stiff problems)")
        if method not in self.METHODS:
            raise InputError(f"scipy method {did_you_mean(method, self.METHODS)}")
        self.method, self.rtol, self.atol = method, float(rtol), float(atol)
        self.name = f"scipy:{method}"
        self.order = {"RK45": 5, "RK23": 3, "DOP853": 8, "Radau": 5}[method]

    def init(self, fun, state, h, space, t_bound=np.inf):
        s = super().init(fun, state, h, space)
        n = state.v.size
        s.extra["qb"] = state.q.copy()
        s.extra["n"] = n

        def f(t, y):
            qb = s.extra["qb"]
            q = space.advance(qb, y[:n])
            a, p = fun(t, q, y[n:2 * n])
            s.nfev += 1
            out = np.empty(2 * n + 1)
            out[:n] = space.chart_velocity(qb, q, y[n:2 * n])
            out[n:2 * n] = a
            out[2 * n] = p
            return out

        y0 = np.concatenate([np.zeros(n), state.v, [state.w]])
        solver = getattr(scipy.integrate, self.method)(
            f, state.t, y0, t_bound, rtol=self.rtol, atol=self.atol, max_step=h)
        s.extra["solver"], s.extra["f"] = solver, f
        return s

    def _sync(self, s):
        solver, n = s.extra["solver"], s.extra["n"]
        x = s.state
        x.t = float(solver.t)
        x.q = s.space.advance(s.extra["qb"], solver.y[:n])
        x.v = solver.y[n:2 * n].copy()
        x.w = float(solver.y[2 * n])

    def _modified(self, s, y):
        solver = s.extra["solver"]
        solver.y = y
        solver.f = s.extra["f"](solver.t, y)
        if hasattr(solver, "sol"):
            solver.sol = None

    # scipy's finite-difference Jacobian (Radau, BDF) multiplies a column's step by 10 each time
    # f does not change along it, with no bound: a wheel angle, on which nothing depends, then
    # reaches an infinite step after ~300 Jacobians. Capped here (relative to the column's scale).
    JAC_FACTOR_MAX = 1e-2

    def step(self, s):
        solver, n = s.extra["solver"], s.extra["n"]
        factor = getattr(solver, "jac_factor", None)
        if factor is not None:
            np.minimum(factor, self.JAC_FACTOR_MAX, out=factor)
        msg = solver.step()
        if solver.status == "failed":
            raise FloatingPointError(f"{self.name} failed at t = {solver.t:.6g}: {msg}")
        s.nstep += 1
        self._sync(s)
        if not s.space.vector_space and np.linalg.norm(solver.y[:n]) > 0.5:
            s.extra["qb"] = s.state.q.copy()
            y = solver.y.copy()
            y[:n] = 0.0
            self._modified(s, y)

    def set_position(self, s, q):
        s.extra["qb"] = np.array(q, dtype=float)       # re-based at q: u = 0
        y = s.extra["solver"].y.copy()
        y[:s.extra["n"]] = 0.0
        self._modified(s, y)
        s.state.q = s.extra["qb"].copy()

    def set_velocity(self, s, v):
        n = s.extra["n"]
        y = s.extra["solver"].y.copy()
        y[n:2 * n] = v
        self._modified(s, y)
        s.state.v = np.array(v, dtype=float)


FIXED = {"euler": Euler, "symplectic_euler": SymplecticEuler, "rk4": RK4, "ab3": AB3}
NAMES = tuple(FIXED) + tuple(f"scipy:{m}" for m in ("RK45", "DOP853", "Radau"))


def make_integrator(name: str, rtol=1e-8, atol=1e-10) -> Integrator:
    """An integrator by name: euler, symplectic_euler, rk4, ab3, scipy:METHOD."""
    if not isinstance(name, str):
        raise InputError(f"integrator must be a name (one of: {', '.join(NAMES)}), got {name!r}")
    if name in FIXED:
        return FIXED[name]()
    if name.startswith("scipy:"):
        return ScipyIntegrator(name.split(":", 1)[1], rtol=rtol, atol=atol)
    raise InputError(f"integrator {did_you_mean(name, NAMES)}")
