"""The simulation loop: step, save, watch for divergence, report.

``simulate(system, q0, v0, T, dt, ...)`` wraps the chosen integrator in the chosen stabilizer
and returns a :class:`~pin_nh.trajectory.Trajectory`. A run that produces a non-finite state,
a residual above ``max_residual`` or an energy far beyond its start stops with
``status = "diverged"`` and keeps everything computed until then; Ctrl-C (or SIGTERM turned
into ``KeyboardInterrupt`` by the CLI) stops it with ``status = "interrupted"``.
"""
from __future__ import annotations

import math
import numbers
import sys
import time

import numpy as np
import pinocchio as pin

from .constraints import RollingContact, SkateContact
from .errors import ConstraintError, InputError
from .integrators import Space, State, make_integrator
from .model import has_free_flyer
from .stabilizers import make_stabilizer
from .trajectory import Trajectory


MAX_STEPS = 1e10                  # beyond this a run would not finish in a lifetime
MAX_SAVED_BYTES = 4 * 2**30       # saved states are preallocated for fixed steps


def _vector(name, x, size):
    try:
        a = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a vector of {size} numbers: {exc}") from exc
    if a.size != size:
        raise InputError(f"{name} has {a.size} entries, the model needs {size}")
    bad = ~np.isfinite(a)
    if bad.any():
        raise InputError(f"{name} has non-finite entries (NaN/Inf) at indices {np.flatnonzero(bad).tolist()}")
    return a.copy()


def _positive(name, x):
    if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x) or x <= 0:
        raise InputError(f"{name} must be a positive finite number, got {x!r}")
    return float(x)


def _whole(name, x):
    """A whole number >= 1 (Python or NumPy integer)."""
    if isinstance(x, bool) or not isinstance(x, numbers.Integral) or x < 1:
        raise InputError(f"{name} must be a whole number >= 1, got {x!r}")
    return int(x)


class _Recorder:
    """Growable arrays for saved states (preallocated for fixed steps)."""

    def __init__(self, n, nq, nv):
        self.n = 0
        self.t = np.empty(n)
        self.q = np.empty((n, nq))
        self.v = np.empty((n, nv))
        self.res = np.empty(n)
        self.H = np.empty(n)
        self.W = np.empty(n)

    def add(self, x, res, H):
        if self.n == self.t.size:
            for k in ("t", "q", "v", "res", "H", "W"):
                a = getattr(self, k)
                setattr(self, k, np.concatenate([a, np.empty_like(a)]))
        i = self.n
        self.t[i], self.q[i], self.v[i], self.res[i], self.H[i], self.W[i] = x.t, x.q, x.v, res, H, x.w
        self.n += 1

    def trajectory(self, **kw):
        n = self.n
        return Trajectory(self.t[:n].copy(), self.q[:n].copy(), self.v[:n].copy(), self.res[:n].copy(),
                          self.H[:n].copy(), self.W[:n].copy(), **kw)


class _Conditioning:
    """Min/max of cond(M) and cond(B M⁻¹ Bᵀ) over the saved states, against a threshold."""

    def __init__(self, threshold):
        self.threshold = float(threshold)
        self.stats = {"M": [math.inf, 0.0, None], "B_Minv_Bt": [math.inf, 0.0, None]}
        self.worst = None

    def add(self, t, cond_M, cond_G) -> bool:
        """Record one saved state; False (the offending value kept) if a number is too large."""
        ok = True
        for key, val in (("M", cond_M), ("B_Minv_Bt", cond_G)):
            st = self.stats[key]
            if math.isfinite(val):
                st[0] = min(st[0], val)
                if val > st[1]:
                    st[1], st[2] = val, float(t)
            if ok and not val <= self.threshold:   # also catches inf and NaN
                self.worst, ok = (key, val), False
        return ok

    def message(self, t, k):
        key, val = self.worst
        name = "cond(M)" if key == "M" else "cond(B M^-1 B^T)"
        return (f"ill-conditioned at t = {t:.6g} (step {k}): {name} = {val:.3g} > max_condition = "
                f"{self.threshold:g}")

    def summary(self) -> dict:
        out = {"max_condition": self.threshold if math.isfinite(self.threshold) else None}
        for key, (lo, hi, t_hi) in self.stats.items():
            out[key] = {"min": lo if math.isfinite(lo) else None, "max": hi, "t_at_max": t_hi}
        if self.worst is not None:
            key, val = self.worst
            out["stopped_on"] = {"matrix": key, "value": val if math.isfinite(val) else None}
        return out


def _fixed_wheels(system, q):
    """Rolling contacts whose wheel centre no joint can move horizontally (at q)."""
    model, data = system.model, system.model.createData()
    pin.computeJointJacobians(model, data, q)
    return [c.name for c in system.constraints if isinstance(c, RollingContact)
            and not np.any(np.abs(pin.getJointJacobian(model, data, c.jid, pin.LOCAL_WORLD_ALIGNED)[:2]) > 1e-12)]


def _unsupported_warnings(system, q0):
    """Wheels fixed to the world; a free flyer held up by contacts that have no normal row (it
    falls through the ground)."""
    robot = system.robot
    model = robot.model
    fixed = _fixed_wheels(system, q0)
    if fixed:
        root = getattr(robot, "root_joint", "none")
        return [f"no joint moves the centre of {', '.join(fixed)} over the ground (root_joint = '{root}'): "
                "those wheels can only stand still; a mobile robot needs root_joint = 'planar' or 'freeflyer'"]
    if not system.constraints or not has_free_flyer(model) or not np.any(model.gravity.linear):
        return []
    out = []
    loose = [c.name for c in system.constraints if isinstance(c, RollingContact) and not c.normal]
    if loose:
        out.append(f"free-flyer joint with rolling contacts without a normal row ({', '.join(loose)}): they do "
                   "not hold the robot up and it falls under gravity; give them normal = true (the default "
                   "with a free flyer) or use a planar root")
    skates = [c.name for c in system.constraints if isinstance(c, SkateContact)]
    if skates:
        out.append(f"free-flyer joint with skate contacts ({', '.join(skates)}): a skate constrains the "
                   "sideways velocity only, not the height, so it does not hold the robot up; use a planar "
                   "root for a sleigh")
    return out


def _accuracy_warnings(stab, traj, H0, system):
    """A run that finished but whose energy balance, or one velocity correction, says it is not
    accurate: a stiff mode past the integrator's stability (a caster's relaxation, rate about
    speed / trail), or a contact through a singular configuration (a wheel near flat)."""
    out = []
    if len(traj) < 2:
        return out
    err = traj.energy_error
    # the scale of the energy that moves: largest kinetic energy plus the range of the potential
    # (a constant in U, e.g. a base's height m g z, must not hide an error)
    idx = np.unique(np.linspace(0, len(traj) - 1, min(len(traj), 2001)).astype(int))
    T = np.array([system.kinetic_energy(traj.q[i], traj.v[i]) for i in idx])
    U = traj.energy[idx] - T
    scale = max(float(T.max()) + float(U.max() - U.min()), 1e-300)
    k = int(np.argmax(err))
    if err[k] > 1e-2 * scale:
        out.append(f"energy balance off by {err[k]:.3g} ({100 * err[k] / scale:.3g} % of the energy in motion, "
                   f"max T + range of U) at t = "
                   f"{traj.t[k]:.6g}: the integration is not accurate at this step; compare with a smaller dt or "
                   "a higher order (seen as causes besides a low order: a stiff mode past the integrator's "
                   "stability, e.g. a caster's relaxation at a rate about speed / trail; a contact through a "
                   "singular configuration, a wheel near flat)")
    jump, t_jump = getattr(stab, "max_correction", 0.0), getattr(stab, "max_correction_t", None)
    vmax = float(np.sqrt((traj.v ** 2).sum(axis=1)).max())
    if t_jump is not None and jump > 1e-3 * (1.0 + vmax):
        out.append(f"a velocity correction changed v by {jump:.3g} at t = {t_jump:.6g} (|v| up to {vmax:.3g}): "
                   "the constraints jumped between two steps (a wheel near flat, whose contact point crosses "
                   "the rim) or the step is far too large for them")
    return out


def _joint_limit_warnings(model, traj):
    """Joints with URDF position limits that the saved states leave (limits are not enforced)."""
    out = []
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq != 1:
            continue
        i = jm.idx_q
        if not (math.isfinite(lo[i]) and math.isfinite(hi[i]) and lo[i] < hi[i]):
            continue
        x = traj.q[:, i]
        bad = np.flatnonzero((x < lo[i] - 1e-9) | (x > hi[i] + 1e-9))
        if bad.size:
            k = bad[0]
            far = float(x[np.argmax(np.maximum(lo[i] - x, x - hi[i]))])
            out.append(f"joint {model.names[j]!r} leaves its URDF limits [{lo[i]:.4g}, {hi[i]:.4g}] at t = "
                       f"{traj.t[k]:.6g} (reaches {far:.4g}): pin_nh does not enforce joint limits")
    return out


def _rescaling_notes(stab, traj):
    """Energy rescaling on a driven system: what its target is made of."""
    if getattr(stab, "name", "") != "energy" or getattr(stab, "work", None) is not None:
        return []
    if not np.abs(traj.work).max() > 1e-9 * max(1.0, abs(float(traj.energy[0]))):   # conservative
        return []
    return ["energy rescaling to H0 + W on a driven system: W is integrated from the computed velocities, "
            "so it carries their accumulated error and the trajectory can be less accurate than without "
            "rescaling (13-15x on the paper's driven wheel; demos/energy_rescaling.md); H = H0 + W holds "
            "to round-off either way"]


def _initial_state_notes(stab, residual_given, vnorm):
    """What happened to an initial state off the constraints (a configuration off the ground, a
    velocity that violates them)."""
    ic = getattr(stab, "initial_correction", None) or {}
    notes = []
    if "heights_before" in ic:
        zmax = max(map(abs, ic["heights_before"]))
        notes.append(f"the initial configuration has contact points off the ground (largest |z| = {zmax:.3g} m): "
                     + (f"the velocity correction moved q onto z = 0 (|dq| = {ic['configuration_change_norm']:.3g})"
                        if "configuration_change_norm" in ic else
                        "no motion of the robot reaches z = 0, so their starting heights are held"))
    if not residual_given > 1e-12 * (1.0 + vnorm):
        return notes
    if ic:
        return notes + [f"the initial velocity violates the constraints (|B v0 + c| = {residual_given:.3g}): the "
                        f"velocity correction projected it at t0 (kinetic energy {ic['kinetic_energy_before']:.6g} -> "
                        f"{ic['kinetic_energy_after']:.6g}; impulse in counters.initial_correction)"]
    how = {"baumgarte": "; Baumgarte makes it decay like exp(-gamma t)",
           "none": "; without stabilization it is carried along"}.get(getattr(stab, "name", ""), "")
    return notes + [f"the initial velocity violates the constraints (|B v0 + c| = {residual_given:.3g}){how}"]


class _ContactHeight:
    """Largest |z| of the rolling contacts' geometric contact points over the saved states.

    A rolling contact (Eq. 15) constrains velocities only: a wheel that starts off the plane
    z = 0 rolls as on a ground at its own height, and one that lifts off or sinks later (a disk
    falling past flat, a free body falling) keeps "rolling" on its lowest point. The run goes
    on, with warnings naming the wheels, the heights and the times.
    """

    def __init__(self, system, tol=1e-6):
        self.contacts = [c for c in system.constraints if isinstance(c, RollingContact)]
        self.tol = tol
        self.worst = (0.0, None, None)     # (|z|, contact, t)
        self.z0 = None                     # heights at the first call (the initial state)
        self.first = None                  # first (change of z, contact, t) away from its start

    def add(self, system, t, q):
        if not self.contacts:
            return
        z = system.contact_heights(t, q)
        if self.z0 is None:
            self.z0 = [float(x) for x in z]
        for con, zi, z0 in zip(self.contacts, z, self.z0):
            if abs(zi) > self.worst[0]:
                self.worst = (abs(zi), con.name, float(t))
            if self.first is None and abs(zi - z0) > self.tol * max(1.0, con.radius):
                self.first = (zi - z0, con.name, float(t))

    def warnings(self):
        out = []
        off = [(con, z) for con, z in zip(self.contacts, self.z0 or ()) if abs(z) > self.tol * max(1.0, con.radius)]
        if off:
            which = ", ".join(f"{con.name} {abs(z):.3g} m {'below' if z < 0 else 'above'}" for con, z in off)
            out.append(f"at the start the contact points are off the ground z = 0 ({which}): the rolling "
                       "constraint acts on velocities, so the wheels roll as on a ground at their own height; "
                       "to put them on z = 0 raise or lower the root (the [initial] root height of a free "
                       "flyer; for a planar root, the root link's height in the URDF)")
        if self.first is not None:
            dz, name, t = self.first
            con = next(c for c in self.contacts if c.name == name)
            why = ("its normal row holds the vertical velocity, not the height, which drifts with the "
                   "integration error (a smaller dt or a higher order holds it closer) or as the wheel nears flat"
                   if con.normal else "the rolling constraint acts on velocities only, so the wheel is no longer "
                   "on the ground (e.g. a disk fallen past flat, or a free flyer without normal rows)")
            out.append(f"{name}: contact point moved {abs(dz):.3g} m {'down' if dz < 0 else 'up'} from its "
                       f"starting height by t = {t:.6g} (largest |z| {self.worst[0]:.3g} m at t = "
                       f"{self.worst[2]:.6g}); {why}")
        return out


def simulate(system, q0, v0, T, dt, integrator="ab3", stabilizer="velocity_correction", gamma=5.0,
             metric="mass", energy=False, t0=0.0, save_every=1, rtol=1e-8, atol=1e-10,
             progress=False, max_residual=1e6, max_energy_factor=1e8, scene=None,
             max_condition=1e10, check_every=20) -> Trajectory:
    """Simulate ``system`` from (q0, v0) over [t0, t0 + T].

    Parameters
    ----------
    integrator : ``euler``, ``symplectic_euler``, ``rk4``, ``ab3`` or ``scipy:METHOD``
        (RK45, DOP853, Radau, ...; then ``dt`` is the largest step and rtol/atol apply).
    stabilizer : ``none``, ``baumgarte`` (gain ``gamma``, Eq. 3) or ``velocity_correction``
        (Eq. 14/16 with ``metric`` "mass" or "euclidean"; ``energy=True`` adds Eq. 17b with
        target H0 + W); or a callable ``integrator -> stabilizer`` building one of
        :mod:`pin_nh.stabilizers` (or a subclass) with other settings.
    save_every : keep every K-th step (the last state is always kept).
    max_condition : the run stops (status "diverged", the message naming the time and the
        value) when cond(M) or cond(B M⁻¹ Bᵀ) at a checked state exceeds it; min/max of both
        over the checked states are in ``summary["condition"]``.
    check_every : condition numbers and contact heights are computed at the saved states at
        least this many steps apart (and the first and last): they cost about one step of a
        small robot. 1 checks every saved state.
    max_residual, max_energy_factor : divergence thresholds on ‖B v + c‖ and on
        |H - H0 - W| / max(1, |H0|).
    """
    model = system.model
    q0 = _vector("q0", q0, model.nq)
    v0 = _vector("v0", v0, model.nv)
    T = _positive("T", T)
    dt = _positive("dt", dt)
    if dt > T:
        raise InputError(f"dt = {dt:g} is larger than T = {T:g}; choose dt <= T")
    save_every = _whole("save_every", save_every)
    check_every = _whole("check_every", check_every)
    rtol, atol = _positive("rtol", rtol), _positive("atol", atol)
    if not isinstance(t0, numbers.Real) or isinstance(t0, bool) or not math.isfinite(t0):
        raise InputError(f"t0 must be a finite number, got {t0!r}")
    if not isinstance(energy, bool):
        raise InputError(f"energy must be True or False, got {energy!r}")
    if isinstance(max_condition, bool) or not isinstance(max_condition, numbers.Real) or not max_condition > 0:
        raise InputError(f"max_condition must be a number > 0 (inf: no limit), got {max_condition!r}")
    integ = make_integrator(integrator, rtol=rtol, atol=atol)
    stab = stabilizer(integ) if callable(stabilizer) else make_stabilizer(
        stabilizer, integ, gamma=gamma, metric=metric, energy=energy)
    space = Space(model, system.robot.is_vector_space())
    t_end = t0 + T
    ratio = T / dt
    if ratio > MAX_STEPS:
        raise InputError(f"T / dt = {ratio:.3g} steps is more than {MAX_STEPS:.0e}; choose a larger dt")
    # fixed steps land on t0 + T: when T is not a whole number of steps the last one is shorter
    nsteps = max(1, int(round(ratio)) if abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio)
                 else int(math.ceil(ratio)))
    h_last = T - (nsteps - 1) * dt
    if integ.fixed_step:
        saved = nsteps // save_every + 2
        size = saved * (model.nq + model.nv + 4) * 8
        if size > MAX_SAVED_BYTES:
            raise InputError(f"keeping {saved:.3g} states would take {size / 2**30:.3g} GiB; "
                             f"use save_every >= {math.ceil(saved * save_every * (model.nq + model.nv + 4) * 8 / MAX_SAVED_BYTES)}")
    system.select_rows(t0, q0)
    rank0 = system.rank
    kw = {"t_bound": t_end} if not integ.fixed_step else {}
    residual_given = system.residual(float(t0), q0, v0)          # of (q0, v0) as given
    s = stab.init(system, State(float(t0), q0, v0, 0.0), dt, space, **kw)
    x = s.state
    rec = _Recorder(nsteps // save_every + 2 if integ.fixed_step else 1024, model.nq, model.nv)
    H0 = system.energy(x.q, x.v)
    escale = max(1.0, abs(H0))
    rec.add(x, system.residual(x.t, x.q, x.v), H0)
    status, message = "ok", ""
    cond = _Conditioning(max_condition)
    if not cond.add(x.t, *system.condition_numbers(x.t, x.q)):
        status, message = "diverged", cond.message(x.t, 0)
    height = _ContactHeight(system)
    height.add(system, x.t, x.q)
    check_stride = save_every * -(-check_every // save_every)   # a multiple of save_every
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=nsteps if integ.fixed_step else None, delay=1.5, file=sys.stderr,
                   unit="step", leave=False, disable=None)
    # a diverging state overflows in numpy before the checks below stop the run with its diagnostic
    numpy_errors = np.seterr(over="ignore", invalid="ignore")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    k = 0
    fixed, step = integ.fixed_step, stab.step
    short_last = nsteps - 1 if fixed and abs(h_last - dt) > 1e-12 * dt else -1   # index of a shorter last step
    t_stop = t_end - 1e-12 * max(1.0, abs(t_end))
    try:
        while status == "ok" and ((k < nsteps) if fixed else (x.t < t_stop)):
            if k == short_last:
                step(s, (h_last, t_end))
            else:
                step(s)
            x = s.state
            k += 1
            last = (k == nsteps) if fixed else (x.t >= t_stop)
            # one dot product per step: a NaN, Inf or overflow in v (from which a bad q comes) or W
            # stops the run before the next step evaluates anything there; saved states test q too
            if not math.isfinite(x.w + x.v.dot(x.v)):
                status, message = "diverged", f"non-finite state (or |v|² overflowing) at t = {x.t:.6g} (step {k})"
                break
            if k % save_every == 0 or last:
                res, H = system.measure(x.t, x.q, x.v)
                if not math.isfinite(res + H):          # NaN anywhere in q or v reaches both
                    status, message = "diverged", f"non-finite state, residual or energy at t = {x.t:.6g} (step {k})"
                    break
                rec.add(x, res, H)
                if res > max_residual:
                    status, message = "diverged", (f"constraint residual {res:.3g} > {max_residual:g} "
                                                   f"at t = {x.t:.6g} (step {k})")
                    break
                if abs(H - H0 - x.w) > max_energy_factor * escale:
                    status, message = "diverged", (f"energy error {abs(H - H0 - x.w):.3g} exceeds "
                                                   f"{max_energy_factor:g} x max(1, |H0|) at t = {x.t:.6g} (step {k})")
                    break
                if k % check_stride == 0 or last:
                    height.add(system, x.t, x.q)
                    if not cond.add(x.t, *system.condition_numbers(x.t, x.q)):
                        status, message = "diverged", cond.message(x.t, k)
                        break
            if bar is not None and k % 256 == 0:
                bar.update(256)
    except KeyboardInterrupt:
        status, message = "interrupted", f"interrupted at t = {x.t:.6g} (step {k})"
    except (FloatingPointError, ConstraintError, np.linalg.LinAlgError, ValueError) as exc:
        # ValueError: also numpy/scipy/math refusing non-finite numbers inside one step (an RK stage)
        status, message = "diverged", f"stopped at t = {x.t:.6g} (step {k}): {exc}"
    finally:
        np.seterr(**numpy_errors)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    if bar is not None:
        bar.close()
    traj = rec.trajectory(status=status, message=message)
    res_after = traj.constraint_residual[1:] if len(traj) > 1 else traj.constraint_residual
    traj.summary = {
        "scene": scene,
        "robot": system.robot.name,
        "nq": model.nq, "nv": model.nv,
        "constraint_rows": system.m,
        "constraint_rank": rank0,
        "mobility": model.nv - rank0,
        "warnings": ([f"constraints admit only v = 0: rank {rank0} of B equals nv = {model.nv} at t0 "
                      "(no motion is compatible with the contacts, e.g. steering that violates Ackermann"
                      + ("; with c != 0 only the one velocity solving B v = -c" if system.rheonomic else "") + ")"]
                     if system.m and rank0 == model.nv else []) + _unsupported_warnings(system, q0)
                    + height.warnings() + _joint_limit_warnings(model, traj) + _accuracy_warnings(stab, traj, H0, system),
        "notes": _initial_state_notes(stab, residual_given, float(np.linalg.norm(v0))) + _rescaling_notes(stab, traj),
        "constraint_rank_changes": system.rank_changes,
        "kernel": system.kernel_note,
        "integrator": integ.name,
        "integrator_order": integ.order,
        "dt": dt, "T": T, "t0": float(t0), "t_final": float(x.t),
        "rtol": rtol if not integ.fixed_step else None,
        "atol": atol if not integ.fixed_step else None,
        "stabilizer": stab.name if stab.name != "energy" else "velocity_correction",
        "stabilizer_params": stab.params(),
        "energy_rescaling": stab.name == "energy",
        "save_every": save_every,
        "steps": s.nstep,
        "rhs_evaluations": s.nfev,
        "wall_time_s": wall,
        "cpu_time_s": cpu,
        "saved_states": len(traj),
        "max_constraint_residual": float(np.max(traj.constraint_residual)),
        "max_constraint_residual_after_start": float(np.max(res_after)),
        "initial_constraint_residual": residual_given,
        "H0": H0,
        "max_energy_error": float(np.max(traj.energy_error)),
        "counters": stab.counters(),
        "condition": dict(cond.summary(), check_every_steps=check_stride),
        "max_contact_height": height.worst[0],
    }
    return traj
