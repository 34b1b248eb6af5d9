"""Peers beside pin_nh in the benchmark: MuJoCo and PyBullet simulating the same rolling disk.

Each peer gets the disk of pin_nh's ``rolling_disk`` scene as one free body: a thin cylinder
of the scene's radius with the mass and inertia of Pinocchio's disk body, on a plane with
frictional contact, started at the disk frame's placement and twist at pin_nh's consistent
initial state, at several time steps.

* MuJoCo (PyPI ``mujoco``, the ``[bench]`` extra): condim 3 (no torsional friction, like
  pin_nh's two-row rolling constraint), in two settings: MuJoCo's defaults (semi-implicit
  Euler, pyramidal friction cones) and a tighter one (RK4, elliptic cones, noslip iterations).
* PyBullet (PyPI ``pybullet``, optional): lateral friction only, no damping.

Both are scored with the same body-level measure as pin_nh against the same reference: max
over saved times of ‖log6(M_ref⁻¹ M)‖ (pose) and of the LOCAL twist error, plus the slip
velocity of the material point at the geometric contact point (for pin_nh that is its
constraint residual ‖B v + c‖) and the penetration of the ground.

A peer that is not installed is skipped with a message; with ``CI=true`` in the environment a
missing mujoco is an error, so that CI cannot skip it silently.
"""
from __future__ import annotations

import math
import os
import time

import numpy as np
import pinocchio as pin

from .errors import InputError

LOST = 1.0   # a pose error this large (about a radian or a metre) means the motion is lost: not compared
DTS_FULL = (0.01, 0.005, 0.002, 0.001, 5e-4, 2e-4, 1e-4)
DTS_QUICK = (0.005, 0.001, 2e-4)
SETTINGS = {
    "default": {"integrator": "Euler", "cone": "pyramidal", "noslip_iterations": 0},
    "rk4-elliptic-noslip": {"integrator": "RK4", "cone": "elliptic", "noslip_iterations": 20},
}


def disk_parameters(scene):
    """Radius, thickness, body joint, mass, CoM and inertia (joint frame) and axle of the disk.

    The thickness is r/1000: pin_nh's contact is the rim of the disk's mid-plane, and a thick
    peer's cylinder would roll on the edge of its rim instead (2 cm, the URDF's collision
    cylinder, lowers the contact by (t/2) sin(lean) and changes the motion)."""
    from .constraints import RollingContact
    rolls = [c for c in scene.constraints if isinstance(c, RollingContact)]
    if len(rolls) != 1:
        raise InputError(f"the peers' disk needs a scene with one rolling contact, {scene.name!r} has {len(rolls)}")
    con = rolls[0]
    model = scene.robot.model
    jid = scene.robot.joint_id(con.joint)
    for k in range(1, model.njoints):
        if k != jid and model.inertias[k].mass > 0:
            raise InputError(f"the peers' disk is one free body: joint {model.names[k]!r} of {scene.name!r} "
                             "carries mass besides the disk")
    I = model.inertias[jid]
    thickness = 1e-3 * con.radius
    return {"radius": con.radius, "thickness": thickness, "joint": con.joint, "jid": jid, "mass": float(I.mass),
            "com": np.array(I.lever), "inertia": np.array(I.inertia), "axle": con.axle.copy()}


def _f(*xs):
    """Numbers for MJCF attributes, written exactly (shortest round-trip repr)."""
    return " ".join(repr(float(x)) for x in xs)


def disk_xml(p, M0, dt, setting, friction=1.0, g=9.81):
    """MJCF of the disk as a free body above a plane, starting at placement ``M0``."""
    s = SETTINGS[setting]
    quat = pin.Quaternion(M0.rotation).coeffs()  # x y z w
    I = p["inertia"]
    ax = p["axle"]
    t, c = M0.translation, p["com"]
    return f"""<mujoco model="rolling_disk">
  <option timestep="{_f(dt)}" gravity="0 0 {_f(-g)}" integrator="{s['integrator']}" cone="{s['cone']}"
          noslip_iterations="{s['noslip_iterations']}"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" friction="{_f(friction)} 0 0" condim="3"/>
    <body name="disk" pos="{_f(*t)}" quat="{_f(quat[3], quat[0], quat[1], quat[2])}">
      <freejoint/>
      <inertial pos="{_f(*c)}" mass="{_f(p['mass'])}"
                fullinertia="{_f(I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])}"/>
      <geom name="rim" type="cylinder" size="{_f(p['radius'], 0.5 * p['thickness'])}" zaxis="{_f(*ax)}"
            friction="{_f(friction)} 0 0" condim="3"/>
    </body>
  </worldbody>
</mujoco>"""


def _down(a):
    az = a[2]
    n = math.sqrt(max(1.0 - az * az, 1e-300))
    return np.array([az * a[0] / n, az * a[1] / n, -(1.0 - az * az) / n])


def run_mujoco(mujoco, p, M0, V0, T, dt, save_dt, setting, g=9.81):
    """One MuJoCo run: saved times, placements, LOCAL twists, slip and penetration, CPU time."""
    m = mujoco.MjModel.from_xml_string(disk_xml(p, M0, dt, setting, g=g))
    d = mujoco.MjData(m)
    R0 = M0.rotation
    d.qvel[:3] = R0 @ V0[:3]          # free joint: world linear velocity of the body origin
    d.qvel[3:] = V0[3:]               # and the angular velocity in the body frame
    mujoco.mj_forward(m, d)
    n = int(round(T / dt))
    every = max(1, int(round(save_dt / dt)))
    ns = n // every + 1
    qpos = np.empty((ns, 7))
    qvel = np.empty((ns, 6))
    qpos[0], qvel[0] = d.qpos, d.qvel
    k = 1
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for i in range(1, n + 1):
        mujoco.mj_step(m, d)
        if i % every == 0:
            qpos[k], qvel[k] = d.qpos, d.qvel
            k += 1
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    samples = []
    for qp, qv in zip(qpos[:k], qvel[:k]):
        R = pin.Quaternion(qp[3], qp[4], qp[5], qp[6]).toRotationMatrix()
        samples.append((R, qp[:3].copy(), qv[:3].copy(), R @ qv[3:]))
    return _run_record(p, np.arange(k) * every * dt, samples, cpu, wall, n)


def _run_record(p, t, samples, cpu, wall, steps):
    """Placements, LOCAL twists, slip and penetration from (R, position, world velocity of the
    body origin, world angular velocity) samples of the disk frame."""
    Ms, Vs, slip, pen = [], [], [], []
    r = p["radius"]
    finite = True
    for R, x, v, w in samples:
        finite = finite and bool(np.all(np.isfinite(x)) and np.all(np.isfinite(R)))
        Ms.append(pin.SE3(R, x))
        Vs.append(np.concatenate([R.T @ v, R.T @ w]))
        dd = _down(R @ p["axle"])
        vc = v + np.cross(w, r * dd)   # material point at the geometric contact point
        slip.append(math.hypot(vc[0], vc[1]))
        pen.append(-(x[2] + r * dd[2]))
    return {"t": t, "M": Ms, "V": np.array(Vs), "slip": np.array(slip), "penetration": np.array(pen),
            "cpu_time_s": cpu, "wall_time_s": wall, "steps": steps, "status": "ok" if finite else "diverged"}


def run_pybullet(pb, p, M0, V0, T, dt, save_dt, setting, g=9.81):
    """One PyBullet run (DIRECT mode): the disk as a cylinder body whose frame has z along the
    axle (Bullet's cylinder axis) and its origin at the centre of mass; no damping, friction 1,
    no rolling or spinning friction."""
    A = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), p["axle"]).toRotationMatrix()
    Ib = A.T @ p["inertia"] @ A
    if np.abs(Ib - np.diag(np.diag(Ib))).max() > 1e-12 * np.abs(Ib).max() or np.abs(p["com"]).max() > 1e-12:
        raise InputError("the PyBullet disk needs its centre of mass at the disk frame and principal axes "
                         "along the axle")
    cid = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0.0, 0.0, -g, physicsClientId=cid)
        pb.setTimeStep(dt, physicsClientId=cid)
        plane = pb.createMultiBody(0.0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid),
                                   physicsClientId=cid)
        shape = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=p["radius"], height=p["thickness"],
                                        physicsClientId=cid)
        R0 = M0.rotation
        quat = pin.Quaternion(R0 @ A).coeffs()
        body = pb.createMultiBody(p["mass"], shape, basePosition=M0.translation.tolist(),
                                  baseOrientation=quat.tolist(), physicsClientId=cid)
        for b in (plane, body):
            pb.changeDynamics(b, -1, lateralFriction=1.0, spinningFriction=0.0, rollingFriction=0.0,
                              restitution=0.0, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
        pb.changeDynamics(body, -1, localInertiaDiagonal=np.diag(Ib).tolist(), physicsClientId=cid)
        pb.resetBaseVelocity(body, linearVelocity=(R0 @ V0[:3]).tolist(), angularVelocity=(R0 @ V0[3:]).tolist(),
                             physicsClientId=cid)
        n = int(round(T / dt))
        every = max(1, int(round(save_dt / dt)))
        raw = [(pb.getBasePositionAndOrientation(body, physicsClientId=cid),
                pb.getBaseVelocity(body, physicsClientId=cid))]
        cpu0, wall0 = time.process_time(), time.perf_counter()
        for i in range(1, n + 1):
            pb.stepSimulation(physicsClientId=cid)
            if i % every == 0:
                raw.append((pb.getBasePositionAndOrientation(body, physicsClientId=cid),
                            pb.getBaseVelocity(body, physicsClientId=cid)))
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    finally:
        pb.disconnect(cid)
    samples = []
    for (pos, orn), (lin, ang) in raw:
        R = pin.Quaternion(orn[3], orn[0], orn[1], orn[2]).toRotationMatrix() @ A.T
        samples.append((R, np.array(pos), np.array(lin), np.array(ang)))
    return _run_record(p, np.arange(len(raw)) * every * dt, samples, cpu, wall, n)


PEERS = {
    "mujoco": {"module": "mujoco", "run": run_mujoco, "settings": SETTINGS, "required_in_ci": True,
               "install": "pip install 'pin_nh[bench]'"},
    "pybullet": {"module": "pybullet", "run": run_pybullet, "settings": {"default": {}}, "required_in_ci": False,
                 "install": "pip install pybullet"},
}


def _quiet_import(module):
    """Import ``module`` with the process's stdout and stderr closed (pybullet's C code prints
    its build time on import); Python exceptions still propagate."""
    import ctypes
    import importlib
    import sys
    try:
        fds = [sys.stdout.fileno(), sys.stderr.fileno()]
    except (AttributeError, OSError, ValueError):   # no real file descriptors (captured): nothing to hide
        return importlib.import_module(module)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(null, fd)
        return importlib.import_module(module)
    finally:
        ctypes.CDLL(None).fflush(None)
        for fd, sv in zip(fds, saved):
            os.dup2(sv, fd)
            os.close(sv)
        os.close(null)


def _import_peer(name):
    spec = PEERS[name]
    try:
        return _quiet_import(spec["module"])
    except ImportError:
        if spec["required_in_ci"] and os.environ.get("CI", "").lower() == "true":
            raise
        return None


def mujoco_disk_comparison(scene, header, reference, pin_points, quick=False, repeat=1):
    """Run MuJoCo on the scene's disk at several time steps and score it beside pin_nh."""
    return disk_comparison("mujoco", scene, header, reference, pin_points, quick=quick, repeat=repeat)


def disk_comparison(peer, scene, header, reference, pin_points, quick=False, repeat=1):
    """Run a peer (``mujoco`` or ``pybullet``) on the scene's disk at several time steps and
    score it beside pin_nh (CPU time: the median over ``repeat`` runs, in this process)."""
    spec = PEERS[peer]
    mod = _import_peer(peer)
    if mod is None:
        return {"skipped": f"{spec['module']} is not installed ({spec['install']}); {peer} comparison skipped"}
    from .bench import body_placements
    p = disk_parameters(scene)
    model = scene.robot.model
    g = float(np.linalg.norm(model.gravity.linear))
    q0, v0 = np.array(header["q0"]), np.array(header["v0"])
    (M0,), V0 = body_placements(model, p["joint"], [q0], [v0])
    T, save_dt = header["T"], header["save_dt"]
    points = []
    for setting in spec["settings"]:
        for dt in (DTS_QUICK if quick else DTS_FULL):
            runs = [spec["run"](mod, p, M0, V0[0], T, dt, save_dt, setting, g=g) for _ in range(max(1, repeat))]
            run = runs[-1]
            run["cpu_time_s"] = float(np.median([r["cpu_time_s"] for r in runs]))
            run["wall_time_s"] = float(np.median([r["wall_time_s"] for r in runs]))
            qr, vr = reference(run["t"])
            Mr, Vr = body_placements(model, p["joint"], qr, vr)
            pose = np.array([np.linalg.norm(pin.log6(a.actInv(b)).vector) for a, b in zip(Mr, run["M"])])
            twist = np.linalg.norm(run["V"] - Vr, axis=1)
            finite = bool(np.all(np.isfinite(pose)))
            idx = np.unique(np.linspace(0, len(run["t"]) - 1, min(len(run["t"]), 201)).round().astype(int))
            points.append({
                "peer": peer, "setting": setting, **spec["settings"][setting], "dt": dt, "steps": run["steps"],
                "status": run["status"] if finite else "diverged",
                "cpu_time_s": run["cpu_time_s"], "wall_time_s": run["wall_time_s"],
                "pose_error": float(np.nanmax(pose)), "twist_error": float(np.nanmax(twist)),
                "max_slip": float(np.nanmax(run["slip"])), "median_slip": float(np.nanmedian(run["slip"])),
                "max_penetration": float(np.nanmax(run["penetration"])),
                "series": {"t": run["t"][idx].tolist(), "pose_error": pose[idx].tolist(),
                           "slip": run["slip"][idx].tolist()}})
    import importlib.metadata as md
    try:
        version = md.version(spec["module"])
    except md.PackageNotFoundError:
        version = getattr(mod, "__version__", "?")
    return {"peer": peer, "scene": scene.name, "version": version, "body_joint": p["joint"],
            "model": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in p.items() if k != "jid"},
            "friction": 1.0, "settings": spec["settings"], "points": points,
            "comparison": compare(points, pin_points)}


def _summary(p):
    return None if p is None else {"line": p["line"], "dt": p["dt"], "rtol": p["rtol"], "cpu_time_s": p["cpu_time_s"],
                                   "pose_error": p["pose_error"], "max_residual": p["max_residual"]}


def compare(peer_points, pin_points):
    """For each peer run: the cheapest pin_nh run reaching the same pose error (any method,
    and fixed-step only), which is faster; and the smallest error each reaches."""
    ok_pin = [p for p in pin_points if p["status"] == "ok" and "pose_error" in p]
    rows = []
    for m in peer_points:
        row = {"setting": m["setting"], "dt": m["dt"], "pose_error": m["pose_error"], "cpu_time_s": m["cpu_time_s"],
               "lost": bool(m["pose_error"] >= LOST)}
        for key, fixed in (("pin_nh", False), ("pin_nh_fixed_step", True)):
            if row["lost"]:
                row[key], row[f"peer_faster_than_{key}"] = None, None
                continue
            cand = [p for p in ok_pin if p["pose_error"] <= m["pose_error"] and not (fixed and p["rtol"] is not None)]
            best = min(cand, key=lambda p: p["cpu_time_s"]) if cand and m["status"] == "ok" else None
            row[key] = _summary(best)
            row[f"peer_faster_than_{key}"] = None if best is None else bool(m["cpu_time_s"] < best["cpu_time_s"])
        rows.append(row)
    ok_peer = [m for m in peer_points if m["status"] == "ok"]
    return {"rows": rows,
            "peer_best_pose_error": min((m["pose_error"] for m in ok_peer), default=None),
            "pin_nh_best_pose_error": min((p["pose_error"] for p in ok_pin), default=None)}


NAMES = {"mujoco": "MuJoCo", "pybullet": "PyBullet"}
CONTACT = {"mujoco": "plane contact with friction {f:g}, condim 3 (no torsional friction)",
           "pybullet": "plane contact with lateral friction {f:g}, no rolling or spinning friction, no damping"}


def markdown_section(peers, results):
    """The report's section on the peers."""
    out = []
    for peer, m in peers.items():
        name = NAMES.get(peer, peer)
        out += [f"## {name} on the rolling disk", ""]
        if "skipped" in m:
            out += [f"Skipped: {m['skipped']}.", ""]
            continue
        mod = m["model"]
        out += [f"{name} {m['version']}: the {m['scene']} disk as one free body (cylinder r = {mod['radius']:g} m, "
                f"thickness {mod['thickness']:g} m, m = {mod['mass']:g} kg, the same inertia and initial state), "
                + CONTACT.get(peer, "").format(f=m["friction"]) + ". Scored like pin_nh with the pose error "
                "max ‖log6(M_ref⁻¹ M)‖ of the disk frame against the same reference. Slip = horizontal speed of "
                "the material point at the geometric contact point (pin_nh: its constraint residual).", "",
                "| setting | dt | CPU [s] | pose error | twist error | max slip [m/s] | median slip | max penetration [m] "
                "| cheapest pin_nh run at that pose error | CPU [s] | cheapest fixed-step pin_nh run | CPU [s] |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        rows = {(r["setting"], r["dt"]): r for r in m["comparison"]["rows"]}
        for p in m["points"]:
            r = rows[(p["setting"], p["dt"])]
            cells = []
            for key in ("pin_nh", "pin_nh_fixed_step"):
                b = r.get(key)
                if b is None:
                    why = "motion lost (pose error >= 1)" if r["lost"] else "none reaches it"
                    cells += [why if p["status"] == "ok" else p["status"], ""]
                else:
                    step = f"dt={b['dt']:g}" if b["rtol"] is None else f"rtol={b['rtol']:g}"
                    who = f"{name} faster" if r[f"peer_faster_than_{key}"] else "pin_nh faster"
                    cells += [f"{b['line']} ({step}): {b['pose_error']:.2e}", f"{b['cpu_time_s']:.3f} ({who})"]
            out.append(f"| {p['setting']} | {p['dt']:g} | {p['cpu_time_s']:.3f} | {p['pose_error']:.2e} | "
                       f"{p['twist_error']:.2e} | {p['max_slip']:.2e} | {p['median_slip']:.2e} | "
                       f"{p['max_penetration']:.2e} | " + " | ".join(cells) + " |")
        c = m["comparison"]
        best = c["peer_best_pose_error"]
        out += ["", f"Smallest pose error reached: {name} " + ("—" if best is None else f"{best:.2e}")
                + f", pin_nh {c['pin_nh_best_pose_error']:.2e}.", ""]
    return out
