"""Reference solutions that do not come from the code under test.

Each reference is a closed form or a quadrature of the reduced (constraint-free) equations of
motion, derived by hand for its scene; the tests and the benchmark score pin_nh against them.
Configurations and velocities are returned in Pinocchio's coordinates of the scene's model.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.integrate


def rolling_wheel_consistent_velocity(phi0=-1.0, xdot0=0.0, ydot0=0.0, thetadot0=-1.0, phidot0=0.0):
    """The paper's initial velocity made consistent by the minimum-norm projection (M = I).

    Null space of B: n1 = (cos φ, sin φ, 0, 1)/√2 (rolling) and n2 = (0, 0, 1, 0) (turning),
    in Pinocchio's order (x, y, φ, θ). Projecting v0 gives θ̇ = (ẋ cos φ + ẏ sin φ + θ̇0)/2.
    """
    thetadot = 0.5 * (xdot0 * math.cos(phi0) + ydot0 * math.sin(phi0) + thetadot0)
    return np.array([math.cos(phi0) * thetadot, math.sin(phi0) * thetadot, phidot0, thetadot])


def rolling_wheel(t, x0=0.0, y0=0.0, phi0=-1.0, theta0=0.0, phidot0=0.0, thetadot0=-0.5):
    """Exact motion of the paper's wheel with u1 = 2 cos t, u2 = sin t (from a consistent state).

    Reduced equations (m = 1, r = 1, I = 1): (m r² + I) θ̈ = u1 → θ̈ = cos t, I φ̈ = u2 → φ̈ = sin t,
    θ = θ0 + θ̇0 t + 1 - cos t, φ = φ0 + φ̇0 t + t - sin t; ẋ = cos φ θ̇, ẏ = sin φ θ̇ integrated by
    adaptive quadrature (scipy.integrate.quad, rtol 1e-13) interval by interval.
    Returns (q, v) arrays of shape (N, 4) in Pinocchio's order (x, y, φ, θ).
    """
    t = np.asarray(t, dtype=float)
    theta = theta0 + thetadot0 * t + 1.0 - np.cos(t)
    thetadot = thetadot0 + np.sin(t)
    phi = phi0 + phidot0 * t + t - np.sin(t)
    phidot = phidot0 + 1.0 - np.cos(t)

    def xd(s):
        return math.cos(phi0 + phidot0 * s + s - math.sin(s)) * (thetadot0 + math.sin(s))

    def yd(s):
        return math.sin(phi0 + phidot0 * s + s - math.sin(s)) * (thetadot0 + math.sin(s))

    x = np.empty_like(t)
    y = np.empty_like(t)
    order = np.argsort(t)
    tx, ty, prev = x0, y0, 0.0
    for i in order:
        ti = float(t[i])
        tx += scipy.integrate.quad(xd, prev, ti, epsabs=1e-15, epsrel=1e-13, limit=200)[0]
        ty += scipy.integrate.quad(yd, prev, ti, epsabs=1e-15, epsrel=1e-13, limit=200)[0]
        x[i], y[i], prev = tx, ty, ti
    q = np.stack([x, y, phi, theta], axis=-1)
    v = np.stack([np.cos(phi) * thetadot, np.sin(phi) * thetadot, phidot, thetadot], axis=-1)
    return q, v
