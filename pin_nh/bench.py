"""Speed against error: work-precision sweeps of integrators x stabilizers x step sizes.

``pin-nh bench [SCENE ...] [--out DIR] [--quick]`` runs, for each scene of :data:`CASES`, every
integrator (Euler, symplectic Euler, RK4, AB3 over several dt; scipy DOP853 and Radau over
several tolerances) under every stabilizer (none, Baumgarte Eq. 3 with a few γ, the velocity
correction Eq. 14/16 in the euclidean and the mass metric, and the latter with energy rescaling
Eq. 17b), scores each run against the scene's reference and writes

* ``results.json`` (schema below), ``report.md`` (tables, observed orders, what to pick),
* per scene ``SCENE_work_precision.png`` (log error vs log CPU time, one line per
  integrator + stabilizer; error vs dt beside it), ``SCENE_residual.png`` and
  ``SCENE_energy.png`` (residual and energy error vs time at one step size),
* the MuJoCo and PyBullet comparisons on the rolling disk (:mod:`pin_nh.peers`) when they are
  installed.

Every method starts from the same *consistent* initial state: the scene's velocity projected
onto {B v + c = 0} in the mass metric (Eq. 16). The velocity correction would do that itself at
t = 0, ``none`` and ``baumgarte`` would not, and the error comparison would then measure the
initial violation instead of the methods.

Errors of one run, at its saved times t_k (fixed steps: every ``save_dt``; scipy: every step):
``q_error = max_k ‖pin.difference(q_ref(t_k), q_k)‖``, ``v_error = max_k ‖v_k - v_ref(t_k)‖``,
``max_residual = max_k ‖B v_k + c‖``, ``energy_error = max_k |H_k - (H0 + W_k)| / |H0|``
(divided by 1 instead when H0 = 0). CPU time is ``time.process_time`` around the integration
loop, measured inside the worker process (``cpu_time_s`` of the run's summary).

Sweeps go through a :class:`concurrent.futures.Executor`: a local process pool by default, or
a Dask cluster (``--executor dask --scheduler ADDRESS``, ``distributed.Client.get_executor``).

results.json schema (``SCHEMA_VERSION``)::

    {"schema": 1, "quick": bool, "created_by": "pin-nh bench", "executor": str, "workers": int,
     "wall_time_s": float, "versions": {"pin_nh", "pinocchio", "numpy", "scipy", "mujoco"?},
     "skipped": {SCENE: reason},
     "scenes": {SCENE: {"reference": {"kind": "closed_form" | "quadrature" | "tight_run",
                                       "description": str},
                        "T": float, "save_dt": float, "q0": [...], "v0": [...] (consistent),
                        "observed_orders": [{"line", "integrator", "nominal", "observed",
                                              "dts": [...], "observed_v", "dts_v"}],
                        "points": [POINT, ...]}},
     "peers": {"mujoco" | "pybullet": {...} | {"skipped": reason}}}

    POINT = {"scene", "line", "integrator", "stabilizer", "gamma", "metric", "energy",
             "dt" (fixed step; scipy: largest step), "rtol", "atol" (scipy only, else null),
             "status" ("ok" | "diverged" | "interrupted"), "message", "warnings" (numerical
             warnings raised during the run, e.g. by scipy's Radau), "steps", "rhs_evaluations",
             "cpu_time_s", "wall_time_s" (medians over "repeats" timings), "repeats",
             "q_error", "v_error", "max_residual", "energy_error",
             "series": {"t", "residual", "energy_error"} (at most 201 samples),
             and for scenes with a body measure (rolling_disk): "body_joint", "pose_error",
             "twist_error" (see :func:`body_errors`)}

Numbers that are not finite (a diverged run's error) are written as null.
``skipped`` maps default scenes missing from the installation to the reason. The peer entry
is described in :mod:`pin_nh.peers` (``points`` of MuJoCo runs with ``pose_error``,
``twist_error``, ``max_slip``, ``median_slip``, ``max_penetration``, ``cpu_time_s``; and
``comparison.rows``: for each MuJoCo run the cheapest pin_nh run reaching its pose error).

scipy's methods run with their largest step set to ``save_dt``, so that every method delivers
at least one state per ``save_dt`` (a sparser output would flatter them: fewer, larger steps
and fewer times to be scored at).
"""
from __future__ import annotations

import abc
import argparse
import concurrent.futures
import json
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import scipy.integrate

from .errors import InputError, did_you_mean
from .trajectory import _atomic_write, json_default, finite_json

SCHEMA_VERSION = 1
PICK_RESIDUAL = 1e-10
FIXED_INTEGRATORS = ("euler", "symplectic_euler", "rk4", "ab3")
SCIPY_INTEGRATORS = ("scipy:DOP853", "scipy:Radau")
NOMINAL_ORDER = {"euler": 1, "symplectic_euler": 1, "rk4": 4, "ab3": 3}

# (label, stabilizer, gamma, metric, energy)
STABILIZERS_FULL = (
    ("none", "none", 0.0, "mass", False),
    ("baumgarte γ=1", "baumgarte", 1.0, "mass", False),
    ("baumgarte γ=5", "baumgarte", 5.0, "mass", False),
    ("baumgarte γ=10", "baumgarte", 10.0, "mass", False),
    ("vc euclidean", "velocity_correction", 0.0, "euclidean", False),
    ("vc mass", "velocity_correction", 0.0, "mass", False),
    ("vc mass + energy", "velocity_correction", 0.0, "mass", True),
)
STABILIZERS_QUICK = (STABILIZERS_FULL[0], STABILIZERS_FULL[2], STABILIZERS_FULL[5], STABILIZERS_FULL[6])


# --------------------------------------------------------------------------------------------
# references
# --------------------------------------------------------------------------------------------
class Reference(abc.ABC):
    """A reference motion: ``ref(t) -> (q, v)`` arrays (N x nq, N x nv); ``kind`` and text."""

    kind = "closed_form"
    description = ""

    @abc.abstractmethod
    def __call__(self, t):
        """(q, v) of the reference at the times ``t``."""


class FunctionReference(Reference):
    """A function of :mod:`pin_nh.references` called as ``fn(t, **kwargs)``."""

    def __init__(self, name, kwargs, kind, description):
        self.name, self.kwargs, self.kind, self.description = name, dict(kwargs), kind, description

    def __call__(self, t):
        from . import references
        return getattr(references, self.name)(np.asarray(t, dtype=float), **self.kwargs)


class TightReference(Reference):
    """A tight-tolerance run of the same equations: scipy DOP853 (rtol 1e-12, atol 1e-14) on
    Eq. 1-2 without stabilization, in segments of ``segment`` seconds, each in the chart
    u ↦ q_b ⊕ u at its start, the velocity projected (Eq. 16, mass metric) between segments.
    Dense output gives q and v at any time. It checks consistency and convergence, not the
    model: it is not independent of the code under test."""

    kind = "tight_run"

    def __init__(self, scene, q0, v0, T, t0=0.0, rtol=1e-12, atol=1e-14, segment=0.5):
        from .integrators import Space
        self.scene = scene
        self.description = (f"tight-tolerance run (scipy DOP853, rtol {rtol:g}, atol {atol:g}, "
                            f"segments of {segment:g} s): not independent of the code under test")
        system = _load(scene)[1]()
        space = Space(system.model, system.robot.is_vector_space())
        n = system.model.nv
        self.segments = []
        q, v, t = np.array(q0, float), np.array(v0, float), float(t0)
        t_end = t0 + T
        system.select_rows(t, q)
        while t < t_end - 1e-12:
            t1 = min(t + segment, t_end)
            qb = q.copy()

            def f(tt, y, qb=qb):
                qq = space.advance(qb, y[:n])
                a, _ = system.rhs(tt, qq, y[n:])
                return np.concatenate([space.chart_velocity(qb, qq, y[n:]), a])

            sol = scipy.integrate.solve_ivp(f, (t, t1), np.concatenate([np.zeros(n), v]), method="DOP853",
                                            rtol=rtol, atol=atol, dense_output=True)
            if sol.status != 0:
                raise RuntimeError(f"reference run of {scene} failed at t = {sol.t[-1]:.6g}: {sol.message}")
            self.segments.append((t, t1, qb, sol.sol))
            y = sol.y[:, -1]
            q = space.advance(qb, y[:n])
            v = system.project(t1, q, y[n:], "mass")
            t = t1
        self._space = None

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_space"] = None
        return d

    def __call__(self, t):
        from .integrators import Space
        if self._space is None:
            system = _load(self.scene)[1]()
            self._space = Space(system.model, system.robot.is_vector_space())
        t = np.atleast_1d(np.asarray(t, dtype=float))
        starts = np.array([s[0] for s in self.segments])
        n = self._space.model.nv
        qs, vs = [], []
        for ti in t:
            i = max(0, min(len(self.segments) - 1, int(np.searchsorted(starts, ti, side="right")) - 1))
            _, _, qb, sol = self.segments[i]
            y = sol(ti)
            qs.append(self._space.advance(qb, y[:n]))
            vs.append(y[n:])
        return np.array(qs), np.array(vs)


def consistent_state(system, q0, v0, t0=0.0):
    """The scene's initial state with v projected onto {B v + c = 0} (Eq. 16, mass metric)."""
    system.select_rows(t0, q0)
    v = system.project(t0, q0, v0, "mass")
    return np.array(q0, float), np.array(v, float)


def _wheel_reference(scene, q0, v0, T):
    from .references import rolling_wheel_consistent_velocity
    expected = rolling_wheel_consistent_velocity(phi0=q0[2], xdot0=scene.v0[0], ydot0=scene.v0[1],
                                                 thetadot0=scene.v0[3], phidot0=scene.v0[2])
    if not np.allclose(expected, v0, atol=1e-12):  # the projection and the hand formula must agree
        raise RuntimeError(f"rolling_wheel: projected v0 {v0} differs from the closed form {expected}")
    kw = dict(x0=q0[0], y0=q0[1], phi0=q0[2], theta0=q0[3], phidot0=v0[2], thetadot0=v0[3])
    return FunctionReference("rolling_wheel", kw, "quadrature",
                             "reduced equations in closed form (θ, φ), x and y by adaptive quadrature "
                             "(pin_nh.references.rolling_wheel)")


class _Tight:
    """Factory of a tight-run reference (picklable, unlike a lambda)."""

    def __call__(self, scene, q0, v0, T):
        return TightReference(scene.path or scene.name, q0, v0, T)


def _sleigh_reference(scene, q0, v0, T):
    """The sleigh's closed form with m, I, a and the blade offset read off the Pinocchio model
    (one body on a planar root, the skate frame on the body x axis)."""
    from .constraints import SkateContact
    model = scene.robot.model
    skates = [c for c in scene.constraints if isinstance(c, SkateContact)]
    if scene.robot.root_joint != "planar" or model.njoints != 2 or len(skates) != 1:
        return TightReference(scene.path or scene.name, q0, v0, T)
    frame = model.frames[skates[0].fid]
    blade = frame.placement
    inertia = model.inertias[1]
    if not (frame.parentJoint == 1 and np.allclose(blade.rotation @ skates[0].direction, [1.0, 0.0, 0.0])
            and abs(blade.translation[1]) < 1e-12 and abs(inertia.lever[1]) < 1e-12):
        return TightReference(scene.path or scene.name, q0, v0, T)
    offset = -float(blade.translation[0])
    kw = dict(mass=float(inertia.mass), inertia=float(inertia.inertia[2, 2]),
              a=float(inertia.lever[0]) + offset, v0=float(v0[0]), omega0=float(v0[2]), root_offset=offset,
              x0=float(q0[0]), y0=float(q0[1]), theta0=math.atan2(q0[3], q0[2]))
    return FunctionReference("chaplygin_sleigh", kw, "closed_form",
                             "closed form v = V tanh(k(t - t0)), ω = W sech(k(t - t0)), heading by the "
                             "Gudermannian, blade path by quadrature (pin_nh.references.chaplygin_sleigh)")


class SteadyCircleReference(Reference):
    """Steady circular rolling of the thin disk: lean constant, heading and spin at constant
    rates, the contact point on a circle (ẋ = r θ̇ cos ψ, ẏ = r θ̇ sin ψ integrated in closed
    form); the spin rate from :func:`pin_nh.references.rolling_disk_steady_circle`.
    q = [x, y, ψ, φ, θ] in the rolling_disk model's order."""

    kind = "closed_form"
    description = ("steady circle in closed form: lean constant, heading and spin at the rates of "
                   "pin_nh.references.rolling_disk_steady_circle, contact point on a circle")

    def __init__(self, q0, v0, radius):
        self.q0, self.v0, self.r = np.array(q0, float), np.array(v0, float), float(radius)

    def __call__(self, t):
        t = np.asarray(t, dtype=float).reshape(-1)
        x0, y0, psi0, phi0, th0 = self.q0
        W, spin = self.v0[2], self.v0[4]
        psi = psi0 + W * t
        R = self.r * spin / W
        q = np.stack([x0 + R * (np.sin(psi) - math.sin(psi0)), y0 - R * (np.cos(psi) - math.cos(psi0)), psi,
                      np.full_like(t, phi0), th0 + spin * t], axis=-1)
        v = np.stack([self.r * spin * np.cos(psi), self.r * spin * np.sin(psi), np.full_like(t, W),
                      np.zeros_like(t), np.full_like(t, spin)], axis=-1)
        return q, v


def _disk_reference(scene, q0, v0, T):
    """The steady circle if the scene starts on one (checked against the steady-motion
    condition), otherwise a tight run."""
    from .references import rolling_disk_steady_circle
    names = scene.robot.joint_names()
    if names == ["x", "y", "heading", "lean", "spin"] and len(scene.constraints) == 1 and v0[2] != 0:
        r = scene.constraints[0].radius
        g = float(np.linalg.norm(scene.robot.model.gravity.linear))
        steady = rolling_disk_steady_circle(r, float(q0[3]), float(v0[2]), g=g)
        if abs(v0[3]) < 1e-12 and abs(steady["spin_rate"] - v0[4]) <= 1e-9 * abs(v0[4]):
            return SteadyCircleReference(q0, v0, r)
    return TightReference(scene.path or scene.name, q0, v0, T)


@dataclass(frozen=True)
class Case:
    """A benchmarked scene: its reference, horizon and step sizes (full and quick)."""

    scene: str
    reference: object
    T: float = 10.0
    dts: tuple = (0.1, 0.05, 0.02, 0.01, 0.005, 0.002)
    rtols: tuple = (1e-4, 1e-6, 1e-8, 1e-10)
    quick_T: float = 5.0
    quick_dts: tuple = (0.04, 0.02, 0.01)
    quick_rtols: tuple = (1e-5, 1e-8)
    save_dt: float = 0.1
    max_step: float | None = None   # largest step of scipy's methods (None: save_dt)
    notes: str = ""
    extra: dict = field(default_factory=dict)


CASES = {
    "rolling_wheel": Case("rolling_wheel", _wheel_reference),
    "chaplygin_sleigh": Case("chaplygin_sleigh", _sleigh_reference),
    "rolling_disk": Case("rolling_disk", _disk_reference, extra={"body_joint": "spin"}),
}
DEFAULT_SCENES = ("rolling_wheel", "chaplygin_sleigh", "rolling_disk")


def case_for(name) -> Case:
    """The benchmark case of a scene; a scene without one gets a tight-run reference."""
    if name in CASES:
        return CASES[name]
    return Case(name, _Tight())


# --------------------------------------------------------------------------------------------
# one point of the sweep (runs in a worker)
# --------------------------------------------------------------------------------------------
_SCENES = {}


def _load(name):
    """(scene, system factory) by scene name or path, cached per process."""
    key = str(name)
    if key not in _SCENES:
        from .scene import get_scene
        scene = get_scene(key)
        _SCENES[key] = (scene, scene.system)
    return _SCENES[key]


def _downsample(n, k=201):
    return np.unique(np.linspace(0, n - 1, min(n, k)).round().astype(int))


def score(model, traj, reference, H0=None):
    """Global errors of a trajectory against a reference at the saved times (module doc)."""
    qr, vr = reference(traj.t)
    n = len(traj.t)
    dq = np.array([np.linalg.norm(pin.difference(model, qr[k], traj.q[k])) for k in range(n)])
    dv = np.linalg.norm(traj.v - vr, axis=1)
    H0 = traj.energy[0] if H0 is None else H0
    scale = abs(H0) if H0 != 0 else 1.0
    e = traj.energy_error / scale
    return {"q_error": float(dq.max()), "v_error": float(dv.max()),
            "max_residual": float(traj.constraint_residual.max()), "energy_error": float(e.max()),
            "q_error_t": dq, "energy_error_t": e}


def body_placements(model, joint, qs, vs):
    """World placements (SE3) and LOCAL twists (6-vectors) of a joint's frame along (q, v)."""
    data = model.createData()
    jid = model.getJointId(joint)
    Ms, Vs = [], []
    for q, v in zip(qs, vs):
        pin.forwardKinematics(model, data, q, v)
        Ms.append(data.oMi[jid].copy())
        Vs.append(data.v[jid].vector.copy())
    return Ms, np.array(Vs)


def body_errors(model, joint, t, qs, vs, reference):
    """Pose and twist errors of one body against the reference, the measure shared with peers
    that do not use pin_nh's coordinates: max_k ‖log6(M_ref(t_k)⁻¹ M_k)‖ and
    max_k ‖V_k - V_ref(t_k)‖ (LOCAL twists)."""
    qr, vr = reference(t)
    M, V = body_placements(model, joint, qs, vs)
    Mr, Vr = body_placements(model, joint, qr, vr)
    pose = max(float(np.linalg.norm(pin.log6(a.actInv(b)).vector)) for a, b in zip(Mr, M))
    return {"body_joint": joint, "pose_error": pose, "twist_error": float(np.linalg.norm(V - Vr, axis=1).max())}


def run_point(point: dict) -> dict:
    """Simulate one point of the sweep and score it (the executor's task; picklable input)."""
    from .simulate import simulate
    scene, make_system = _load(point["scene_path"])
    q0, v0 = np.array(point["q0"]), np.array(point["v0"])
    fixed = point["rtol"] is None
    save_every = max(1, int(round(point["save_dt"] / point["dt"]))) if fixed else 1
    kw = {} if fixed else {"rtol": point["rtol"], "atol": point["atol"]}
    cpu, wall = [], []
    for _ in range(max(1, int(point.get("repeat", 1)))):
        system = make_system()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            traj = simulate(system, q0, v0, T=point["T"], dt=point["dt"], integrator=point["integrator"],
                            stabilizer=point["stabilizer"], gamma=point["gamma"] or 5.0, metric=point["metric"],
                            energy=point["energy"], save_every=save_every, scene=point["scene"], **kw)
        cpu.append(traj.summary["cpu_time_s"])
        wall.append(traj.summary["wall_time_s"])
    s = traj.summary
    out = {k: point[k] for k in ("scene", "line", "integrator", "stabilizer", "gamma", "metric", "energy",
                                 "dt", "rtol", "atol")}
    out.update(status=traj.status, message=traj.message, steps=s["steps"], rhs_evaluations=s["rhs_evaluations"],
               cpu_time_s=float(np.median(cpu)), wall_time_s=float(np.median(wall)), repeats=len(cpu),
               warnings=sorted({f"{w.category.__name__}: {w.message}" for w in caught}))
    sc = score(system.model, traj, point["reference"])
    idx = _downsample(len(traj.t))
    out.update({k: sc[k] for k in ("q_error", "v_error", "max_residual", "energy_error")})
    if point.get("body_joint"):
        out.update(body_errors(system.model, point["body_joint"], traj.t, traj.q, traj.v, point["reference"]))
    out["series"] = {"t": traj.t[idx].tolist(), "residual": traj.constraint_residual[idx].tolist(),
                     "energy_error": sc["energy_error_t"][idx].tolist()}
    return out


def line_label(integrator, stab_label):
    return f"{integrator} + {stab_label}"


def sweep_points(name, quick=False, repeat=1):
    """The points of one scene's sweep and the scene's benchmark header (reference, q0, v0)."""
    case = case_for(name)
    scene, make_system = _load(name)
    system = make_system()
    q0, v0 = consistent_state(system, scene.q0, scene.v0)
    T = case.quick_T if quick else case.T
    ref = case.reference(scene, q0, v0, T)
    stabs = STABILIZERS_QUICK if quick else STABILIZERS_FULL
    fixed = ("euler", "rk4", "ab3") if quick else FIXED_INTEGRATORS
    scipys = ("scipy:DOP853",) if quick else SCIPY_INTEGRATORS
    base = {"scene": scene.name, "scene_path": str(scene.path or name), "q0": q0.tolist(), "v0": v0.tolist(),
            "T": T, "save_dt": case.save_dt, "reference": ref, "body_joint": case.extra.get("body_joint"),
            "repeat": int(repeat)}
    points = []
    for label, stab, gamma, metric, energy in stabs:
        common = dict(base, stabilizer=stab, gamma=gamma if stab == "baumgarte" else None, metric=metric,
                      energy=energy)
        for integ in fixed:
            for dt in (case.quick_dts if quick else case.dts):
                points.append(dict(common, line=line_label(integ, label), integrator=integ, dt=dt,
                                   rtol=None, atol=None))
        for integ in scipys:
            for rtol in (case.quick_rtols if quick else case.rtols):
                points.append(dict(common, line=line_label(integ, label), integrator=integ,
                                   dt=case.max_step or case.save_dt, rtol=rtol, atol=rtol * 1e-2))
    header = {"reference": {"kind": ref.kind, "description": ref.description}, "T": T, "save_dt": case.save_dt,
              "q0": q0.tolist(), "v0": v0.tolist(), "start": "consistent: scene v0 projected (Eq. 16, mass)"}
    if case.notes:
        header["notes"] = case.notes
    if case.extra.get("body_joint"):
        header["body_joint"] = case.extra["body_joint"]
    return points, header, ref


# --------------------------------------------------------------------------------------------
# executors
# --------------------------------------------------------------------------------------------
class _DaskExecutor:
    """``distributed.Client(address).get_executor()`` with the client closed on exit."""

    def __init__(self, address):
        try:
            import distributed
        except ImportError as exc:
            raise InputError("--executor dask needs the 'distributed' package: pip install 'pin_nh[bench]'") from exc
        try:
            self.client = distributed.Client(address, timeout=30)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from exc
        self.executor = self.client.get_executor()
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def __enter__(self):
        return self.executor

    def __exit__(self, *exc):
        self.client.close()


def make_executor(kind="process", scheduler=None, workers=None):
    """A context manager giving a :class:`concurrent.futures.Executor` and its worker count."""
    if kind == "process":
        if scheduler:
            raise InputError("--scheduler is for --executor dask")
        n = workers or min(2, os.cpu_count() or 1)
        return concurrent.futures.ProcessPoolExecutor(max_workers=n), n
    if kind == "dask":
        if not scheduler:
            raise InputError("--executor dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")
        d = _DaskExecutor(scheduler)
        return d, d.workers
    if kind == "serial":
        return _Serial(), 1
    raise InputError(f"executor {did_you_mean(kind, ['process', 'dask', 'serial'])}")


class _Serial(concurrent.futures.Executor):
    """Runs tasks in the calling process (debugging, profiling)."""

    def submit(self, fn, *args, **kwargs):
        f = concurrent.futures.Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
            f.set_exception(exc)
        return f

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def run_sweep(points, executor, progress=False):
    """Run ``points`` through ``executor``; results in the order of ``points``."""
    futures = [executor.submit(run_point, p) for p in points]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(points), unit="run", file=sys.stderr, leave=False, disable=None)
    results = []
    for f in futures:
        results.append(f.result())
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return results


# --------------------------------------------------------------------------------------------
# analysis
# --------------------------------------------------------------------------------------------
def lines_of(points):
    """Points grouped by line label, in first-seen order."""
    out = {}
    for p in points:
        out.setdefault(p["line"], []).append(p)
    return out


def _slope(pts, key, floor):
    ok = sorted((p for p in pts if p["status"] == "ok" and floor < p[key] < 1.0), key=lambda p: p["dt"])[:3]
    if len(ok) < 2:
        return None, [p["dt"] for p in ok]
    return float(np.polyfit(np.log([p["dt"] for p in ok]), np.log([p[key] for p in ok]), 1)[0]), [p["dt"] for p in ok]


def observed_orders(points, floor=1e-10):
    """Slopes of log error vs log dt of each fixed-step line over its finest three step sizes
    whose runs finished with errors in (``floor``, 1): ``observed`` from q_error,
    ``observed_v`` from v_error (round-off in the configuration, which grows with the number
    of steps, can flatten the first before the second)."""
    rows = []
    for line, pts in lines_of(points).items():
        integ = pts[0]["integrator"]
        if integ not in NOMINAL_ORDER:
            continue
        obs, dts = _slope(pts, "q_error", floor)
        obs_v, dts_v = _slope(pts, "v_error", floor)
        rows.append({"line": line, "integrator": integ, "nominal": NOMINAL_ORDER[integ], "observed": obs,
                     "dts": dts, "observed_v": obs_v, "dts_v": dts_v})
    return rows


def cheapest(points, target, key="q_error", max_residual=math.inf, fixed_step=False):
    """The finished run of least CPU time whose error is at most ``target`` (or None), among
    runs whose constraint residual stays below ``max_residual`` (and fixed-step runs only if
    ``fixed_step``)."""
    ok = [p for p in points if p["status"] == "ok" and p[key] <= target and p["max_residual"] <= max_residual
          and not (fixed_step and p["rtol"] is not None)]
    return min(ok, key=lambda p: p["cpu_time_s"]) if ok else None


# --------------------------------------------------------------------------------------------
# output
# --------------------------------------------------------------------------------------------
def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


INTEGRATOR_COLORS = {"euler": "C0", "symplectic_euler": "C1", "rk4": "C2", "ab3": "C3", "scipy:DOP853": "C4",
                     "scipy:Radau": "C5", "scipy:RK45": "C6"}
STABILIZER_MARKS = "osD^vP*Xh"


def _stab_label(line):
    return line.split(" + ", 1)[1]


def plot_scene(name, points, out, peers=None):
    """Work-precision (q error vs CPU time; q error vs dt), residual and energy plots.

    Colour = integrator, marker = stabilizer; scipy's methods dashed. The residual and energy
    plots have one panel per stabilizer, each run at the step nearest 0.01 s (scipy: the
    middle tolerance)."""
    plt = _plt()
    out = Path(out)
    paths = []
    lines = lines_of(points)
    stabs = list(dict.fromkeys(_stab_label(ln) for ln in lines))
    fig, axes = plt.subplots(1, 2, figsize=(17, 6.5))
    for line, pts in lines.items():
        ok = [p for p in pts if p["status"] == "ok" and p["q_error"] > 0]
        if not ok:
            continue
        integ = pts[0]["integrator"]
        c = INTEGRATOR_COLORS.get(integ, "k")
        m = STABILIZER_MARKS[stabs.index(_stab_label(line)) % len(STABILIZER_MARKS)]
        ls = "--" if integ.startswith("scipy") else "-"
        axes[0].loglog([p["cpu_time_s"] for p in ok], [p["q_error"] for p in ok], ls, color=c, marker=m, ms=4,
                       lw=1, label=line, mfc="none")
        if pts[0]["rtol"] is None:
            axes[1].loglog([p["dt"] for p in ok], [p["q_error"] for p in ok], ls, color=c, marker=m, ms=4, lw=1,
                           mfc="none")
    from .peers import NAMES
    styles = iter([("k", ":"), ("k", "-."), ("0.5", ":"), ("0.5", "-.")])
    for peer in peers or []:
        for setting in dict.fromkeys(p["setting"] for p in peer["points"]):
            color, ls = next(styles, ("0.7", ":"))
            pp = [p for p in peer["points"] if p["status"] == "ok" and p["setting"] == setting]
            label = f"{NAMES.get(peer['peer'], peer['peer'])} {setting} (pose error of the disk)"
            axes[0].loglog([p["cpu_time_s"] for p in pp], [p["pose_error"] for p in pp], ls, color=color,
                           marker="x", lw=1.5, label=label)
            axes[1].loglog([p["dt"] for p in pp], [p["pose_error"] for p in pp], ls, color=color, marker="x", lw=1.5)
    axes[0].set_xlabel("CPU time of the integration loop [s]")
    axes[0].set_ylabel("max_k ‖q(t_k) ⊖ q_ref(t_k)‖" + (" (peers: disk pose error)" if peers else ""))
    axes[0].set_title(f"{name}: work-precision (colour: integrator, marker: stabilizer)")
    axes[1].set_xlabel("dt [s]")
    axes[1].set_title("error vs step size (fixed-step methods)")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.tight_layout(rect=(0, 0, 0.8, 1))
    fig.legend(handles, labels, fontsize=6, ncol=1, loc="center left", bbox_to_anchor=(0.8, 0.5), frameon=False)
    paths.append(out / f"{name}_work_precision.png")
    fig.savefig(paths[-1], dpi=90)
    plt.close(fig)

    rep = _representative(points)
    ncol = 4
    nrow = max(1, math.ceil(len(stabs) / ncol))
    for key, ylabel, fname in (("residual", "‖B v + c‖₂", "residual"),
                               ("energy_error", "|H - (H0 + W)| / |H0|", "energy")):
        fig, axes = plt.subplots(nrow, ncol, figsize=(15, 4 * nrow), sharex=True, sharey=True, squeeze=False)
        for k, st in enumerate(stabs):
            ax = axes[k // ncol][k % ncol]
            for p in rep:
                if _stab_label(p["line"]) != st:
                    continue
                y = np.maximum(np.asarray(p["series"][key]), 1e-17)
                ls = "--" if p["integrator"].startswith("scipy") else "-"
                step = f"dt={p['dt']:g}" if p["rtol"] is None else f"rtol={p['rtol']:g}"
                ax.semilogy(p["series"]["t"], y, ls, color=INTEGRATOR_COLORS.get(p["integrator"], "k"), lw=1,
                            label=f"{p['integrator']} ({step})")
            ax.set_title(st, fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=6)
        for k in range(len(stabs), nrow * ncol):
            axes[k // ncol][k % ncol].set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("t [s]")
        for row in axes:
            row[0].set_ylabel(ylabel)
        fig.suptitle(f"{name}: {ylabel} over time")
        fig.tight_layout()
        paths.append(out / f"{name}_{fname}.png")
        fig.savefig(paths[-1], dpi=80)
        plt.close(fig)
    return paths


def _representative(points):
    """One finished run per line: the fixed step nearest 0.01 s, scipy's middle tolerance."""
    rep = []
    for line, pts in lines_of(points).items():
        ok = [p for p in pts if p["status"] == "ok"] or pts
        if ok[0]["rtol"] is None:
            rep.append(min(ok, key=lambda p: abs(math.log(p["dt"] / 0.01))))
        else:
            rep.append(sorted(ok, key=lambda p: p["rtol"])[len(ok) // 2])
    return rep


def _fmt(x):
    if x is None:
        return "—"
    if isinstance(x, str):
        return x
    return f"{x:.2e}"


def markdown(results) -> str:
    """The Markdown report of a results dictionary."""
    out = ["# pin_nh work-precision report", ""]
    out.append(f"Generated by `pin-nh bench{' --quick' if results['quick'] else ''}` with "
               f"{results['workers']} {results['executor']} worker(s) in {results['wall_time_s']:.0f} s. "
               "CPU times are `time.process_time` of the integration loop inside the worker; the "
               "machine is shared, so compare ratios within this run. Every method starts from the "
               "consistent initial state (the scene's v0 projected onto B v + c = 0, Eq. 16).")
    out.append("")
    for name, sc in results["scenes"].items():
        pts = sc["points"]
        out += [f"## {name}", "", f"Reference: **{sc['reference']['kind']}** — {sc['reference']['description']}. "
                f"T = {sc['T']:g} s; errors are maxima over the saved times.", "",
                f"![work-precision]({name}_work_precision.png)", "",
                f"![residual]({name}_residual.png) ![energy]({name}_energy.png)", ""]
        out += ["### What to pick", "",
                "Cheapest finished run reaching each q error: among all runs, among runs that also keep the "
                f"constraint residual below {PICK_RESIDUAL:g}, and among fixed-step runs (a fixed step rate, "
                "as a controller loop needs) with that residual.", "",
                "| q error at most | cheapest run | CPU [s] | keeping ‖Bv+c‖ small | CPU [s] | fixed step, ‖Bv+c‖ small | CPU [s] |",
                "|---|---|---|---|---|---|---|"]
        for target in (1e-2, 1e-4, 1e-6, 1e-8, 1e-10):
            cells = []
            for kw in ({}, {"max_residual": PICK_RESIDUAL}, {"max_residual": PICK_RESIDUAL, "fixed_step": True}):
                p = cheapest(pts, target, **kw)
                if p is None:
                    cells += ["not reached", ""]
                else:
                    step = f"dt={p['dt']:g}" if p["rtol"] is None else f"rtol={p['rtol']:g}"
                    cells += [f"{p['line']} ({step}): {_fmt(p['q_error'])}", f"{p['cpu_time_s']:.3f}"]
            out.append(f"| {target:.0e} | " + " | ".join(cells) + " |")
        out += ["", "### Observed orders", "",
                "Slope of log error vs log dt over the finest three step sizes whose runs finished with an error "
                "between 1e-10 and 1.", "",
                "| line | nominal | from q error | dts | from v error | dts |", "|---|---|---|---|---|---|"]
        for r in sc["observed_orders"]:
            obs = "—" if r["observed"] is None else f"{r['observed']:.2f}"
            obs_v = "—" if r.get("observed_v") is None else f"{r['observed_v']:.2f}"
            out.append(f"| {r['line']} | {r['nominal']} | {obs} | {', '.join(f'{d:g}' for d in r['dts'])} | "
                       f"{obs_v} | {', '.join(f'{d:g}' for d in r.get('dts_v', []))} |")
        out += ["", "### All runs", "",
                "| line | dt / rtol | status | steps | rhs | CPU [s] | q error | v error | residual | energy error |",
                "|---|---|---|---|---|---|---|---|---|---|"]
        for p in pts:
            step = f"{p['dt']:g}" if p["rtol"] is None else f"rtol {p['rtol']:g}"
            out.append(f"| {p['line']} | {step} | {p['status']} | {p['steps']} | {p['rhs_evaluations']} | "
                       f"{p['cpu_time_s']:.3f} | {_fmt(p['q_error'])} | {_fmt(p['v_error'])} | "
                       f"{_fmt(p['max_residual'])} | {_fmt(p['energy_error'])} |")
        out.append("")
    peers = results.get("peers", {})
    if peers:
        from .peers import markdown_section
        out += markdown_section(peers, results)
    return "\n".join(out) + "\n"


def _versions():
    import importlib.metadata as md
    v = {"pinocchio": pin.__version__, "numpy": np.__version__, "scipy": scipy.__version__}
    for name in ("pin_nh", "mujoco"):
        try:
            v[name] = md.version(name)
        except md.PackageNotFoundError:
            pass
    return v


def bench(scenes=DEFAULT_SCENES, out="bench", quick=False, executor="process", scheduler=None, workers=None,
          peers=True, plots=True, progress=False, repeat=1):
    """Run the benchmark of ``scenes`` and write results.json, report.md and the plots into ``out``.

    Scenes without a built-in scene file are skipped with a note (``skipped`` in the result).
    Returns the results dictionary."""
    from .scene import builtin_scenes
    out = Path(out)
    available = builtin_scenes()
    wall0 = time.perf_counter()
    results = {"schema": SCHEMA_VERSION, "created_by": "pin-nh bench", "quick": bool(quick), "scenes": {},
               "skipped": {}, "versions": _versions()}
    all_points, headers, refs = [], {}, {}
    for name in scenes:
        if name not in available and not (str(name).endswith(".toml") and Path(name).is_file()) \
                and name not in DEFAULT_SCENES:
            raise InputError(f"scene {did_you_mean(name, available)} (or a path to a .toml scene file)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot use {str(out)!r} as the output folder: {exc}") from exc
    for name in scenes:
        if name not in available and not (str(name).endswith(".toml") and Path(name).is_file()):
            if name in DEFAULT_SCENES:
                results["skipped"][name] = "no built-in scene of that name in this installation"
                continue
            raise InputError(f"scene {did_you_mean(name, available)} (or a path to a .toml scene file)")
        pts, header, ref = sweep_points(name, quick=quick, repeat=repeat)
        headers[name] = header
        refs[name] = ref
        all_points += pts
    ex, nworkers = make_executor(executor, scheduler, workers)
    results["executor"], results["workers"] = executor, nworkers
    with ex as pool:
        res = run_sweep(all_points, pool, progress=progress)
    for name, header in headers.items():
        pts = [r for r in res if r["scene"] == _load(name)[0].name]
        results["scenes"][_load(name)[0].name] = dict(header, observed_orders=observed_orders(pts), points=pts)
    if peers:
        from .peers import PEERS, disk_comparison
        disk = "rolling_disk"
        results["peers"] = {}
        for peer in PEERS:
            if disk in headers:
                results["peers"][peer] = disk_comparison(peer, _load(disk)[0], headers[disk], refs[disk],
                                                         results["scenes"][disk]["points"], quick=quick,
                                                         repeat=repeat)
            else:
                results["peers"][peer] = {"skipped": "the rolling_disk scene is not part of this run"}
    results["wall_time_s"] = time.perf_counter() - wall0
    write(results, out, plots=plots)
    return results


def _reference_json(o):
    return {"kind": o.kind, "description": o.description} if isinstance(o, Reference) else o


def _strict(o):
    """JSON-ready copy: non-finite numbers become null (strict JSON has no NaN/Infinity)."""
    return finite_json(o, _reference_json)


def write(results, out, plots=True):
    out = Path(out)
    text = json.dumps(_strict(results), separators=(",", ":"), default=json_default, allow_nan=False)
    _atomic_write(out / "results.json", (text + "\n").encode())
    if plots:
        for name, sc in results["scenes"].items():
            peers = [m for m in results.get("peers", {}).values() if m.get("scene") == name]
            plot_scene(name, sc["points"], out, peers=peers)
    _atomic_write(out / "report.md", markdown(results).encode())


# --------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------
def add_parser(sub):
    """Add the ``bench`` subcommand to the ``pin-nh`` parser's subparsers."""
    b = sub.add_parser("bench", help="work-precision sweep: integrators x stabilizers x dt, MuJoCo beside")
    b.add_argument("scenes", nargs="*", default=list(DEFAULT_SCENES),
                   help=f"scenes to sweep (default: {' '.join(DEFAULT_SCENES)})")
    b.add_argument("--out", default="bench", help="output folder (default ./bench)")
    b.add_argument("--quick", action="store_true", help="a small sweep (under 2 minutes)")
    b.add_argument("--executor", default="process", choices=("process", "dask", "serial"),
                   help="where the runs go: a local process pool (default), a Dask cluster, or this process")
    b.add_argument("--scheduler", help="Dask scheduler address for --executor dask (tcp://host:8786)")
    b.add_argument("--workers", type=int, help="local process-pool size (default: 2 or the core count)")
    b.add_argument("--repeat", type=int, default=1,
                   help="time every run this many times and keep the median CPU time (default 1)")
    b.add_argument("--no-peers", action="store_true", help="skip the MuJoCo comparison")
    b.add_argument("--quiet", action="store_true")
    b.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks on errors")
    return b


def cmd_bench(args):
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    if args.repeat < 1:
        raise InputError(f"--repeat must be >= 1, got {args.repeat}")
    res = bench(args.scenes, out=args.out, quick=args.quick, executor=args.executor, scheduler=args.scheduler,
                workers=args.workers, peers=not args.no_peers, progress=not args.quiet, repeat=args.repeat)
    if not args.quiet:
        for name, sc in res["scenes"].items():
            best = {t: cheapest(sc["points"], t) for t in (1e-4, 1e-8)}
            msg = "; ".join(f"q error <= {t:.0e}: " + (f"{p['line']} {p['cpu_time_s']:.3f} s" if p else "not reached")
                            for t, p in best.items())
            print(f"{name}: {len(sc['points'])} runs ({sc['reference']['kind']} reference); {msg}")
        for name, why in res["skipped"].items():
            print(f"{name}: skipped ({why})")
        for peer, m in res.get("peers", {}).items():
            print(f"{peer}: " + (m["skipped"] if "skipped" in m else f"{len(m['points'])} runs on {m['scene']}"))
        print(f"wrote {Path(args.out) / 'results.json'}, report.md and plots in {res['wall_time_s']:.1f} s")
    return 0
