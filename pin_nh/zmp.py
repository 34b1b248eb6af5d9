"""Tip-over: the zero-moment point of a free-flying robot and its margin in the support polygon.

The ZMP comes from the robot's momentum, not from the contact multipliers: with G the centre of
mass, ṗ = m c̈ and L̇_G the rates of the centroidal momentum
(``pin.computeCentroidalMomentumTimeVariation`` at the acceleration of the dynamics), the
ground's total force is f = ṗ - m g and its moment about G is L̇_G (Newton-Euler). The moment
about a ground point P is L̇_G + (G - P) × f; the ZMP is the P on z = 0 where its horizontal
components vanish:

    P_x = G_x - (G_z f_x + L̇_y) / f_z,     P_y = G_y - (G_z f_y - L̇_x) / f_z.

Contact forces act at ground points, and a horizontal force at a ground point has no moment
about a horizontal line of the ground, so the ZMP is the centre of pressure of the normal
forces: it lies in the convex hull of the closed contacts' points (the support polygon) exactly
while their normal forces are ≥ 0, and reaches an edge exactly when the normal forces of the
contacts off that edge vanish. The margin is the signed distance from the ZMP to the polygon's
boundary (> 0 inside); with fewer than three non-collinear points the polygon has no inside and
the margin is minus the distance to the segment or point. With f_z ≤ 0 (nothing presses on the
ground: free fall) there is no ZMP and the margin is -inf. Applied forces on the root joint
(external pushes) are not in this balance.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


def zmp(model, data, q, v, a):
    """(ZMP (x, y), f_z) at (q, v, v̇ = a); the ZMP is None when f_z ≤ 0."""
    pin.computeCentroidalMomentumTimeVariation(model, data, q, v, a)
    dh = data.dhg
    mass = data.mass[0]
    G = data.com[0]
    f = dh.linear - mass * model.gravity.linear
    Ld = dh.angular
    if not f[2] > 1e-12 * max(1.0, mass * 9.81):
        return None, float(f[2])
    return (G[0] - (G[2] * f[0] + Ld[1]) / f[2], G[1] - (G[2] * f[1] - Ld[0]) / f[2]), float(f[2])


def hull(points):
    """Convex hull (counter-clockwise, no repeated or collinear points) of 2-D points."""
    pts = sorted(set((round(float(x), 15), round(float(y), 15)) for x, y in points))
    if len(pts) <= 2:
        return pts

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and _cross(out[-2], out[-1], p) <= 1e-15:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return lower[:-1] + upper[:-1]


def _cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segment_distance(p, a, b):
    ax, ay = b[0] - a[0], b[1] - a[1]
    L2 = ax * ax + ay * ay
    s = 0.0 if L2 == 0 else min(1.0, max(0.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / L2))
    return math.hypot(p[0] - a[0] - s * ax, p[1] - a[1] - s * ay)


def margin(p, points, H=None):
    """Signed distance from p to the boundary of the convex hull of ``points`` (> 0 inside);
    -inf without a point or without p. ``H``: that hull, if the caller has it."""
    if p is None or not len(points):
        return -math.inf
    H = hull(points) if H is None else H
    if len(H) == 1:
        return -math.hypot(p[0] - H[0][0], p[1] - H[0][1])
    edges = list(zip(H, H[1:] + H[:1])) if len(H) > 2 else [(H[0], H[1])]
    d = min(_segment_distance(p, a, b) for a, b in edges)
    inside = len(H) > 2 and all(_cross(a, b, p) >= 0 for a, b in edges)
    return d if inside else -d


class SupportPolygon:
    """The ZMP margin of a free-flyer robot over the points of its closed contacts."""

    def __init__(self, system):
        self.system = system
        self.model = system.model
        self.data = system.model.createData()      # its own: the system's kinematics stay as they are

    def points(self, q, which):
        """Ground positions (x, y) of the contact points of the constraints ``which``."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q)
        cons = self.system.constraints
        return [tuple(np.asarray(cons[i].point(model, data))[:2]) for i in which]

    def at(self, q, v, a, which):
        """(ZMP or None, margin, whether the polygon has an inside) with the contacts ``which``
        closed, at v̇ = a."""
        p, _ = zmp(self.model, self.data, q, v, a)
        pts = self.points(q, which)
        H = hull(pts)
        return p, margin(p, pts, H), len(H) > 2
