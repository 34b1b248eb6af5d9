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
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import scipy.linalg

from .errors import InputError


class ConstrainedSystem:
    """A robot, its velocity constraints and its applied forces.

    Parameters
    ----------
    robot : :class:`pin_nh.model.Robot`.
    constraints : sequence of :class:`pin_nh.constraints.Constraint`.
    forces : optional ``tau(t, q, v) -> array(nv)`` of applied generalized forces (joint
        torques). Their power τ·v enters the energy balance H = H0 + W.
    """

    def __init__(self, robot, constraints=(), forces=None, rank_rtol=1e-10, rank_check_interval=200):
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.constraints = list(constraints)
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
        self.rank = self.m
        self.rank_checks = 0
        self.rank_changes = 0
        self._since_check = 0
        self.lam = np.zeros(self.m)  # multipliers of the kept rows, paper's sign (Eq. 1)
        self.tau = np.zeros(self.nv)
        self._zero = np.zeros(self.nv)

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
    def _fill(self, q, v, t, drift):
        model, data = self.model, self.data
        for con, B, c, d in self._views:
            con.fill(model, data, q, v, t, B, c, d if drift else None)

    def evaluate(self, t, q, v=None, drift=False):
        """Fill and return (B, c[, drift]) at (q, t); the drift needs v."""
        if v is None:
            v = self._zero
        if drift:
            pin.forwardKinematics(self.model, self.data, q, v, self._zero)
            pin.computeJointJacobians(self.model, self.data)
        else:
            pin.computeJointJacobians(self.model, self.data, q)
        self._fill(q, v, t, drift)
        return (self.B, self.c, self.drift) if drift else (self.B, self.c)

    def residual(self, t, q, v) -> float:
        """‖B v + c‖₂ over all rows (the paper's constraint error, Figs. 1-2)."""
        if self.m == 0:
            return 0.0
        B, c = self.evaluate(t, q)
        return float(np.linalg.norm(B @ v + c))

    def mobility(self, t=None, q=None) -> int:
        """nv − rank(B): how many independent velocities the constraints leave (at (q, t) if
        given, else at the last row selection). 0 means the constraints are inconsistent
        with any motion: B v + c = 0 admits only one velocity (v = 0 for c = 0)."""
        if q is not None:
            self.select_rows(t, q)
        return self.nv - self.rank

    def select_rows(self, t=None, q=None):
        """Choose linearly independent rows of B (at (q, t) if given, else the current B)."""
        if q is not None:
            self.evaluate(t, q)
        self.rank_checks += 1
        self._since_check = 0
        if self.m == 0:
            return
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

    def _kept(self):
        if self.rows is None:
            return self.B, self.c, self.drift
        r = self.rows
        return self.B[r], self.c[r], self.drift[r]

    # --- dynamics ------------------------------------------------------------------------
    def rhs(self, t, q, v, gamma=0.0):
        """Acceleration v̇ and the power of the non-conservative forces at (t, q, v).

        Solves Eq. 1 with B v̇ = -(Ḃ v + ċ) - γ (B v + c) (γ = 0: no stabilization; γ > 0:
        Baumgarte, Eq. 3). Returns ``(a, power)`` with power = (τ - Bᵀλ)·v, the rate of the
        work W that enters the energy target H0 + W.
        """
        model, data = self.model, self.data
        tau = self.applied(t, q, v)
        if self.m == 0:
            a = pin.aba(model, data, q, v, tau)
            return a, float(tau @ v)
        pin.computeAllTerms(model, data, q, v)
        self._fill(q, v, t, True)
        self._since_check += 1
        if self.rows is None and self.rank_checks == 0 or self._since_check >= self.rank_check_interval:
            self.select_rows()
        B, c, drift = self._kept()
        if self.rank == 0:
            a = pin.aba(model, data, q, v, tau)
            self.lam = np.zeros(0)
            return a, float(tau @ v)
        rhs_c = drift + gamma * (B @ v + c) if gamma else drift
        a = pin.forwardDynamics(model, data, tau, B, rhs_c, 0.0)
        if not np.all(np.isfinite(a)):
            self.select_rows()
            B, c, drift = self._kept()
            rhs_c = drift + gamma * (B @ v + c) if gamma else drift
            a = pin.forwardDynamics(model, data, tau, B, rhs_c, 0.0)
        lam = data.lambda_c          # Pinocchio: M a + b = τ + Bᵀ λ_pin  →  λ = -λ_pin
        self.lam = -lam
        power = float(tau @ v + lam @ (B @ v))
        return a, power

    def multipliers(self):
        """Minimum-norm λ over all rows for the last :meth:`rhs` (Bᵀλ is the same force)."""
        if self.m == 0:
            return np.zeros(0)
        B, _, _ = self._kept()
        f = B.T @ self.lam
        lam, *_ = np.linalg.lstsq(self.B.T, f, rcond=self.rank_rtol)
        return lam

    # --- velocity projection (Eq. 13-16) -----------------------------------------------
    def project(self, t, q, v, metric="mass"):
        """Minimum-norm velocity correction onto {B v + c = 0} (Eq. 16).

        ``metric="euclidean"``: the paper's  ṽ = v - Bᵀ (B Bᵀ)⁻¹ (B v + c)  (Eq. 13, 16).
        ``metric="mass"``: ṽ = v - M⁻¹ Bᵀ (B M⁻¹ Bᵀ)⁻¹ (B v + c), the impulse of least kinetic
        energy (Gauss); both coincide when M ∝ I.
        Returns ``(v_new, dv, impulse)``; ``impulse`` is the generalized impulse -Bᵀμ applied
        (M dv for the mass metric).
        """
        if self.m == 0:
            return v, np.zeros_like(v), np.zeros_like(v)
        self.evaluate(t, q)
        for attempt in range(2):
            B, c, _ = self._kept()
            if self.rank == 0:
                return v, np.zeros_like(v), np.zeros_like(v)
            r = B @ v + c
            if metric == "euclidean":
                W = B.T
            elif metric == "mass":
                pin.crba(self.model, self.data, q)
                pin.cholesky.decompose(self.model, self.data)
                W = np.column_stack([pin.cholesky.solve(self.model, self.data, row) for row in B])
            else:
                raise InputError(f"metric must be 'mass' or 'euclidean', got {metric!r}")
            G = B @ W
            try:
                mu = scipy.linalg.solve(G, r, assume_a="pos", check_finite=False)
            except (np.linalg.LinAlgError, ValueError):
                mu = np.linalg.lstsq(G, r, rcond=self.rank_rtol)[0]
            dv = -(W @ mu)
            v_new = v + dv
            if self.rows is None or attempt == 1:
                break
            # dropped rows must follow: if not, the rank structure changed here
            full = self.B @ v_new + self.c
            # a row set that was independent at the last check can become ill-conditioned as
            # the robot turns (world-axis rows mix): the dropped rows then show it first
            if np.linalg.norm(full) <= self.dropped_row_rtol * (1.0 + np.linalg.norm(self.B @ v)
                                                                 + float(np.abs(self.B).max()) * np.linalg.norm(v_new)):
                break
            self.select_rows()
        impulse = -(B.T @ mu)
        return v_new, dv, impulse
