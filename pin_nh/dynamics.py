"""Constrained forward dynamics (Eq. 1-2) and the velocity projection (Eq. 14/16).

    M(q) v̇ + Bᵀ λ = τ(t, q, v) - b(q, v)          (Eq. 1, F = τ - b)
    B(q) v̇ + Ḃ v + ċ = -γ (B v + c)                 (Eq. 2 differentiated; Eq. 3 when γ > 0)

b collects Coriolis, centrifugal and gravity terms (``pin.nonLinearEffects``). One call to
``pin.computeAllTerms`` per right-hand side gives M, b, the kinematics with zero joint
acceleration (for the drift) and the joint Jacobians; the KKT system is then solved by
Pinocchio's ``forwardDynamics`` (Cholesky of B M⁻¹ Bᵀ in C++).

Redundant rows
--------------
Two coaxial wheels give identical lateral rows, a caster or a steering linkage more. The
system keeps a set of linearly independent rows (rank-revealing QR with column pivoting of
Bᵀ: a row is kept while |R_kk| > ``rank_rtol`` · |R_00|, ``rank_rtol`` = 1e-10) and solves
with those; for consistent redundant rows this is exact, since the dropped rows are
combinations of the kept ones. The rows are chosen at the initial state and chosen again
every ``rank_check_interval`` right-hand sides, or whenever the kept rows stop being
independent (the Cholesky factor breaks down) or a projected velocity leaves a dropped row
violated. The generalized constraint force f = Bᵀλ is unique; :meth:`multipliers` returns the
minimum-norm λ over all rows (least squares with the same relative tolerance).

Compiled kernel
---------------
With rolling and fixed-ground skate contacts only, one right-hand side and one mass-metric
projection are each a single C++ call (:mod:`pin_nh.kernel`): the same Pinocchio algorithms
and contact formulas, on the same ``data`` and buffers. ``kernel="python"`` keeps every step
in the Python path (the reference).
"""
from __future__ import annotations

import copy
import math

import numpy as np
import pinocchio as pin
import scipy.linalg

from .constraints import RollingContact
from .errors import ConstraintError, InputError
from .kernel import make_kernel


class ConstrainedSystem:
    """A robot, its velocity constraints and its applied forces.

    Parameters
    ----------
    robot : :class:`pin_nh.model.Robot`.
    constraints : sequence of :class:`pin_nh.constraints.Constraint`.
    forces : optional ``tau(t, q, v) -> array(nv)`` of applied generalized forces (joint
        torques). Their power τ·v enters the energy balance H = H0 + W.
    kernel : "auto" (the compiled kernel when it covers the constraints), "compiled" (an error
        if it does not) or "python"; see :mod:`pin_nh.kernel`.
    """

    def __init__(self, robot, constraints=(), forces=None, rank_rtol=1e-10, rank_check_interval=200,
                 kernel="auto"):
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        # shallow copies: a constraint keeps, between fill_B and fill_drift, what it computed
        # for this system's q; two systems sharing one constraint object must not share that
        self.constraints = [copy.copy(c) for c in constraints]
        self.forces = forces
        self.nv = robot.nv
        self.m = sum(c.rows for c in self.constraints)
        self.rheonomic = any(c.rheonomic for c in self.constraints)
        self.B = np.zeros((self.m, self.nv))
        self.c = np.zeros(self.m)
        self.drift = np.zeros(self.m)
        self._views = []
        i = 0
        for con in self.constraints:
            sl = slice(i, i + con.rows)
            self._views.append((con, self.B[sl], self.c[sl], self.drift[sl]))
            i += con.rows
        self.rank_rtol = float(rank_rtol)
        self.dropped_row_rtol = 1e-14   # rows chosen again when a dropped row is violated beyond this
        self.rank_check_interval = int(rank_check_interval)
        self.rows = None            # indices of the independent rows in use (None: all)
        self._Bmax = 1.0            # max |B| at the last row selection (scale of the checks)
        self._kept_buf = None
        self.rank = self.m
        self.rank_checks = 0
        self.rank_changes = 0
        self._since_check = 0
        self._lam_pin = np.zeros(self.m)
        self.tau = np.zeros(self.nv)
        self._zero = np.zeros(self.nv)
        self._at = None              # what ``data`` holds: (q, t, with M) - see _positions
        self.correction_norm = None  # ‖ṽ - v‖₂ of the last projection
        # rows that are d/dt of a condition on q (the normal rows of rolling contacts: the contact
        # point's height); correct_positions holds those heights too
        rolling = [con for con in self.constraints if isinstance(con, RollingContact)]
        self._normal_of_rolling = np.array([con.normal for con in rolling], dtype=bool)
        rows, i = [], 0
        for con in self.constraints:
            if isinstance(con, RollingContact) and con.normal:
                rows.append(i + 2)                  # the third row: [t₁, t₂, e_z]
            i += con.rows
        self.holonomic_rows = np.array(rows, dtype=int)
        self.kernel, self.kernel_note = make_kernel(self, kernel)   # note: 'compiled' or why not

    # --- applied forces and energies ---------------------------------------------------
    def applied(self, t, q, v):
        """τ(t, q, v): applied generalized forces."""
        if self.forces is None:
            return self._zero
        return self.forces(t, q, v)

    def kinetic_energy(self, q, v):
        return self.robot.kinetic_energy(q, v)

    def potential_energy(self, q):
        return self.robot.potential_energy(q)

    def energy(self, q, v):
        """H = ½ vᵀ M v + U (Eq. 4)."""
        return self.robot.energy(q, v)

    # --- constraint evaluation ---------------------------------------------------------
    # ``data`` holds the kinematics of one configuration at a time. ``_at`` remembers which:
    # (q object, t, M computed). A projection at q_{n+1} followed by the right-hand side at
    # (q_{n+1}, ṽ) - what every step of a fixed-step method does - then computes the joint
    # Jacobians, M and B once. Callers never modify a q array in place after passing it.
    def _fill_B(self, q, t):
        model, data = self.model, self.data
        kernel = self.kernel
        if kernel is not None and kernel.fill_B():
            return
        for con, B, c, _ in self._views:     # after a kernel failure: raises the contact's own error
            con.fill_B(model, data, q, t, B, c)
        if kernel is not None:               # not reached unless at the threshold's last bit
            raise ConstraintError(f"{self.constraints[kernel.failed].describe()}: degenerate contact geometry")

    def _fill_drift(self, q, v, t):
        if self.kernel is not None:
            self.kernel.fill_drift()
            return
        model, data = self.model, self.data
        for con, _, _, d in self._views:
            con.fill_drift(model, data, q, v, t, d)

    def _cached(self, q, t, with_M):
        at = self._at
        return at is not None and at[0] is q and at[1] == t and (at[2] or not with_M)

    def _positions(self, q, t, with_M):
        """Joint Jacobians (and M if asked) at q, and B, c filled; reused when already there."""
        if self._cached(q, t, with_M):
            return
        self._at = None
        if self.kernel is not None:
            if not self.kernel.positions(q, with_M):
                self._fill_B(q, t)
        else:
            pin.computeJointJacobians(self.model, self.data, q)
            if with_M:
                pin.crba(self.model, self.data, q)
            self._fill_B(q, t)
        self._at = (q, t, with_M)

    def evaluate(self, t, q, v=None, drift=False):
        """Fill and return (B, c[, drift]) at (q, t); the drift needs v."""
        if self.m == 0:
            return (self.B, self.c, self.drift) if drift else (self.B, self.c)
        self._positions(q, t, False)
        if not drift:
            return self.B, self.c
        pin.forwardKinematics(self.model, self.data, q, v, self._zero)
        self._fill_drift(q, v, t)
        return self.B, self.c, self.drift

    def residual(self, t, q, v) -> float:
        """‖B v + c‖₂ over all rows (the paper's constraint error, Figs. 1-2)."""
        if self.m == 0:
            return 0.0
        self._positions(q, t, False)
        r = self.B @ v
        if self.rheonomic:
            r += self.c
        return math.sqrt(r @ r)

    def measure(self, t, q, v):
        """(‖B v + c‖₂, H) at (t, q, v): what a saved state records; one kernel call when the
        kinematics of (q, t) with M are already in ``data`` (after a step's projection)."""
        if self.kernel is not None and self._cached(q, t, True):
            return self.kernel.measure(v)
        return self.residual(t, q, v), self.energy(q, v)

    def contact_heights(self, t, q):
        """Heights z of the rolling contacts' geometric contact points at q, in constraint order."""
        if self.kernel is not None:
            self._positions(q, t, False)
            return self.kernel.heights().tolist()
        pin.forwardKinematics(self.model, self.data, q)
        return [float(c.point(self.model, self.data)[2]) for c in self.constraints if isinstance(c, RollingContact)]

    def holonomic_values(self, t, q):
        """Heights of the contact points whose contacts have a normal row, at q."""
        return np.asarray(self.contact_heights(t, q))[self._normal_of_rolling]

    def correct_positions(self, t, q, target, metric="mass", tol=1e-14, iterations=3):
        """Bring the heights h(q) of the contact points with a normal row back to ``target``.

        The normal rows Bₙ are d/dt of those heights (the rim's lowest point: the envelope
        theorem), i.e. their gradient in the tangent space of q, so this is the position-level
        counterpart of Eq. 16: Gauss-Newton steps q ← q ⊕ (-N Bₙᵀ (Bₙ N Bₙᵀ)⁺ (h(q) - target)),
        N = M⁻¹ (``metric="mass"``) or I, minimum-norm for redundant rows (four wheels on one
        chassis), until max |h - target| <= tol. Returns (q, max |h - target| before); q itself
        when nothing needed correcting.
        """
        dh = self.holonomic_values(t, q) - target
        before = float(np.abs(dh).max()) if dh.size else 0.0
        for _ in range(iterations):
            if not dh.size or np.abs(dh).max() <= tol:
                break
            Bn = self.evaluate(t, q)[0][self.holonomic_rows]
            if metric == "mass":
                M = pin.crba(self.model, self.data, q)
                M = np.triu(M) + np.triu(M, 1).T
                W = np.linalg.solve(M, Bn.T)
            else:
                W = Bn.T
            self._at = None
            mu = np.linalg.lstsq(Bn @ W, dh, rcond=self.rank_rtol)[0]
            step = W @ mu
            if not np.any(step):                 # the heights cannot move (e.g. a planar root)
                break
            q = pin.integrate(self.model, q, -step)
            dh = self.holonomic_values(t, q) - target
        return q, before

    def mobility(self, t=None, q=None) -> int:
        """nv − rank(B): how many independent velocities the constraints leave (at (q, t) if
        given, else at the last row selection). 0 means the constraints are inconsistent
        with any motion: B v + c = 0 admits only one velocity (v = 0 for c = 0)."""
        if q is not None:
            self.select_rows(t, q)
        return self.nv - self.rank

    def condition_numbers(self, t, q):
        """2-norm condition numbers of M(q) and of B M⁻¹ Bᵀ on the kept rows (the blocks of
        the KKT system of Eq. 1-2); ``inf`` when singular, 1 without constraints.

        Both from symmetric eigenvalues, B M⁻¹ Bᵀ formed with Pinocchio's M⁻¹ (two small
        LAPACK calls: this runs during simulations); values are meaningful up to ~1/eps.
        """
        if self.kernel is not None:
            self._positions(q, t, True)
            return self.kernel.conditioning()
        B = None
        if self.m and self.rank:
            self.evaluate(t, q)
            B = self.B[self.rows] if self.rows is not None else self.B
        eig = np.linalg.eigvalsh(pin.crba(self.model, self.data, q))
        cond_M = float(eig[-1] / eig[0]) if eig[0] > 0 else float("inf")
        if B is None:
            return cond_M, 1.0
        if not eig[0] > 0:
            return cond_M, float("inf")
        eg = np.linalg.eigvalsh(B @ pin.computeMinverse(self.model, self.data, q) @ B.T)
        cond_G = float(eg[-1] / eg[0]) if eg[0] > 0 else float("inf")
        return cond_M, cond_G

    def select_rows(self, t=None, q=None):
        """Choose linearly independent rows of B (at (q, t) if given, else the current B)."""
        if q is not None:
            self.evaluate(t, q)
        self.rank_checks += 1
        self._since_check = 0
        if self.m == 0:
            return
        if not np.isfinite(self.B).all():
            raise FloatingPointError("the constraint matrix B(q) has non-finite entries (the state diverged)")
        _, R, piv = scipy.linalg.qr(self.B.T, mode="economic", pivoting=True)
        diag = np.abs(np.diag(R))
        scale = diag[0] if diag.size else 0.0
        rank = int(np.sum(diag > self.rank_rtol * scale)) if scale > 0 else 0
        rows = None if rank == self.m else np.sort(piv[:rank])
        if rank != self.rank or (rows is None) != (self.rows is None) or (
                rows is not None and not np.array_equal(rows, self.rows)):
            if self.rank_checks > 1:
                self.rank_changes += 1
        self.rank, self.rows = rank, rows
        self._Bmax = float(np.abs(self.B).max())
        if rows is not None:
            self._kept_buf = (np.empty((rank, self.nv)), np.empty(rank), np.empty(rank))
        if self.kernel is not None:
            self.kernel.set_rows(range(self.m) if rows is None else rows.tolist())

    def _kept(self, c=True, drift=True):
        """B (and c, drift if asked) on the kept rows: the arrays themselves when all rows are
        kept, else copies into buffers made at the row selection."""
        if self.rows is None:
            return self.B, self.c, self.drift
        r = self.rows
        Bk, ck, dk = self._kept_buf
        self.B.take(r, axis=0, out=Bk)
        if c:
            self.c.take(r, out=ck)
        if drift:
            self.drift.take(r, out=dk)
        return Bk, ck, dk

    # --- dynamics ------------------------------------------------------------------------
    def rhs(self, t, q, v, gamma=0.0):
        """Acceleration v̇ and the power of the non-conservative forces at (t, q, v).

        Solves Eq. 1 with B v̇ = -(Ḃ v + ċ) - γ (B v + c) (γ = 0: no stabilization; γ > 0:
        Baumgarte, Eq. 3). Returns ``(a, power)`` with power = (τ - Bᵀλ)·v, the rate of the
        work W that enters the energy target H0 + W.
        """
        tau = self.applied(t, q, v)
        if self.kernel is not None:
            return self._rhs_kernel(t, q, v, tau, gamma)
        model, data = self.model, self.data
        if self.m == 0:
            return pin.aba(model, data, q, v, tau), float(tau @ v)
        if self._cached(q, t, True):
            pin.nonLinearEffects(model, data, q, v)          # M, J and B are those of q already
            pin.forwardKinematics(model, data, q, v, self._zero)
        else:
            pin.computeAllTerms(model, data, q, v)
            self._fill_B(q, t)
            self._at = (q, t, True)
        self._fill_drift(q, v, t)
        self._since_check += 1
        if self.rank_checks == 0 or self._since_check >= self.rank_check_interval:
            self.select_rows()
        B, c, drift = self._kept(c=bool(gamma))
        if self.rank == 0:
            self._lam_pin = np.zeros(0)
            return pin.aba(model, data, q, v, tau), float(tau @ v)
        rhs_c = drift + gamma * (B @ v + c) if gamma else drift
        a = pin.forwardDynamics(model, data, tau, B, rhs_c, 0.0)
        if not math.isfinite(a @ a):
            self.select_rows()
            B, c, drift = self._kept(c=bool(gamma))
            rhs_c = drift + gamma * (B @ v + c) if gamma else drift
            a = pin.forwardDynamics(model, data, tau, B, rhs_c, 0.0)
        lam = data.lambda_c          # Pinocchio: M a + b = τ + Bᵀ λ_pin  →  λ = -λ_pin
        self._lam_pin = lam
        return a, float(tau @ v + lam @ (B @ v))      # forwardDynamics returns a new array

    def _rhs_kernel(self, t, q, v, tau, gamma):
        """:meth:`rhs` in one kernel call (same steps: kinematics, B, drift, KKT on the kept rows)."""
        kernel = self.kernel
        reuse = self._cached(q, t, True)
        self._at = None
        out = kernel.rhs(q, v, tau, reuse, gamma)
        if out is None:                       # a degenerate contact: _fill_B raises its own error
            self._fill_B(q, t)
        self._at = (q, t, True)
        self._since_check += 1
        if self.rank_checks == 0 or self._since_check >= self.rank_check_interval:
            rows = self.rows
            self.select_rows()                # on B of q, which the kernel just filled
            if (rows is None) != (self.rows is None) or (rows is not None and not np.array_equal(rows, self.rows)):
                out = kernel.rhs(q, v, tau, True, gamma)
        self._lam_pin = None                  # in the kernel until asked for
        a, power = out
        if not math.isfinite(power):          # NaN when a is not finite (or v overflows)
            self.select_rows()
            a, power = kernel.rhs(q, v, tau, True, gamma)
        return a, power

    @property
    def lam(self):
        """Multipliers of the kept rows for the last :meth:`rhs`, with the paper's sign (Eq. 1)."""
        if self._lam_pin is None:
            self._lam_pin = self.kernel.lam()
        return -self._lam_pin

    def multipliers(self, t, q, v, gamma=0.0):
        """Minimum-norm λ over all rows at (t, q, v) (Bᵀλ, the generalized constraint force,
        is the same for every choice of rows): the kept rows' multipliers spread over all rows
        by least squares with the rank tolerance."""
        self.rhs(t, q, v, gamma)
        if self.m == 0:
            return np.zeros(0)
        B, _, _ = self._kept(c=False, drift=False)
        f = B.T @ self.lam
        lam, *_ = np.linalg.lstsq(self.B.T, f, rcond=self.rank_rtol)
        return lam

    # --- velocity projection (Eq. 13-16) -----------------------------------------------
    def project(self, t, q, v, metric="mass"):
        """Minimum-norm velocity correction onto {B v + c = 0} (Eq. 16).

        ``metric="euclidean"``: the paper's  ṽ = v - Bᵀ (B Bᵀ)⁻¹ (B v + c)  (Eq. 13, 16).
        ``metric="mass"``: ṽ = v - M⁻¹ Bᵀ (B M⁻¹ Bᵀ)⁻¹ (B v + c), the impulse of least kinetic
        energy (Gauss); both coincide when M ∝ I. For c = 0 and independent rows the mass
        projection is Pinocchio's ``impulseDynamics`` (perfectly inelastic impact) in C++.
        Returns the corrected velocity (a new array).
        """
        if metric not in ("mass", "euclidean"):
            raise InputError(f"metric must be 'mass' or 'euclidean', got {metric!r}")
        if self.m == 0:
            self.correction_norm = 0.0
            return v.copy()
        if self.rank_checks == 0:
            self.select_rows(t, q)
        mass = metric == "mass"
        if mass and self.kernel is not None:
            return self._project_kernel(t, q, v)
        v_new = self._project_python(t, q, v, mass)
        dv = v_new - v
        self.correction_norm = math.sqrt(dv @ dv)
        return v_new

    def _project_python(self, t, q, v, mass):
        """:meth:`project` with numpy and Pinocchio's Python bindings (the reference path)."""
        self._positions(q, t, mass)
        for attempt in range(2):
            if self.rank == 0:
                return v.copy()
            fast = mass and not self.rheonomic
            B, c, _ = self._kept(c=not fast, drift=False)
            if fast:     # kept rows are independent: Cholesky is safe
                v_new = pin.impulseDynamics(self.model, self.data, v, B, 0.0, 0.0)   # a new array
            else:
                r = B @ v + c
                if mass:
                    pin.cholesky.decompose(self.model, self.data)
                    W = np.column_stack([pin.cholesky.solve(self.model, self.data, row) for row in B])
                else:
                    W = B.T
                G = B @ W
                try:
                    mu = scipy.linalg.solve(G, r, assume_a="pos", check_finite=False)
                except (np.linalg.LinAlgError, ValueError):
                    mu = np.linalg.lstsq(G, r, rcond=self.rank_rtol)[0]
                v_new = v - W @ mu
            if self.rows is None or attempt == 1:
                break
            full = self.B @ v_new
            if self.rheonomic:
                full += self.c
            if self._dropped_rows_follow(v, v_new, math.sqrt(full @ full)):
                break
            self.select_rows()
        return v_new

    def _dropped_rows_follow(self, v, v_new, full):
        """Whether the rows left out of the projection hold at v_new too (``full`` = ‖B v_new + c‖
        over all rows); if not, the rank structure changed here and the rows are chosen again."""
        scale = 1.0 + self._Bmax * (math.sqrt(v @ v) + math.sqrt(v_new @ v_new))
        return full <= self.dropped_row_rtol * scale

    def _project_kernel(self, t, q, v):
        """:meth:`project` (mass metric, c = 0) in one kernel call: Pinocchio's impulseDynamics on
        the kept rows, with the same check that dropped rows follow."""
        for attempt in range(2):
            reuse = self._cached(q, t, True)
            self._at = None
            out = self.kernel.project(q, v, reuse)
            if out is None:                   # a degenerate contact: _fill_B raises its own error
                self._fill_B(q, t)
            self._at = (q, t, True)
            v_new, full, self.correction_norm = out
            if self.rows is None or attempt == 1 or self._dropped_rows_follow(v, v_new, full):
                break
            self.select_rows()
        return v_new

    def impulse(self, q, dv):
        """The generalized impulse M(q) dv that produces a velocity jump dv."""
        M = pin.crba(self.model, self.data, q)
        self._at = None
        return M @ dv
