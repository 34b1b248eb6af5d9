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


@dataclass
class State:
    """Time, configuration (nq), velocity (nv) and accumulated work W."""

    t: float
    q: np.ndarray
    v: np.ndarray
    w: float = 0.0

    def copy(self):
        return State(self.t, self.q.copy(), self.v.copy(), self.w)


class Space:
    """How configurations move: ``pin.integrate`` and the chart map of stage velocities.

    Planar joints are moved by an SE(2) exponential of our own: Pinocchio 4.1's loses the
    sideways part of a step when the turn per step is small (relative error ~1e-16/φ²; at
    φ = 1e-8 rad the sideways displacement is lost altogether), which a wheeled base driving
    almost straight hits at every step. Here (1 - cos φ)/φ = 2 sin²(φ/2)/φ has no cancellation.
    """

    def __init__(self, model, vector_space: bool):
        self.model = model
        self.vector_space = vector_space
        self.planar = [(j.idx_q, j.idx_v) for j in model.joints[1:] if j.shortname() == "JointModelPlanar"]

    def advance(self, q, dq):
        out = pin.integrate(self.model, q, dq)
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

    def chart_velocity(self, q_base, q, v):
        """u̇ for u = q ⊖ q_base given the velocity v at q (v itself on a vector space)."""
        if self.vector_space:
            return v
        return pin.dDifference(self.model, q_base, q, pin.ArgumentPosition.ARG1) @ v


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
    METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")

    def __init__(self, method="DOP853", rtol=1e-8, atol=1e-10):
        if method not in self.METHODS:
            raise InputError(f"scipy method {did_you_mean(method, self.METHODS)}")
        self.method, self.rtol, self.atol = method, float(rtol), float(atol)
        self.name = f"scipy:{method}"
        self.order = {"RK45": 5, "RK23": 3, "DOP853": 8, "Radau": 5, "BDF": 5, "LSODA": 12}[method]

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

    def step(self, s):
        solver, n = s.extra["solver"], s.extra["n"]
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
