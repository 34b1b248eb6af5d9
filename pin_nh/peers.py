"""Peers beside pin_nh in the benchmark: MuJoCo simulating the same rolling disk.

MuJoCo (PyPI ``mujoco``, the ``[bench]`` extra) gets the disk of pin_nh's ``rolling_disk``
scene as one free body: a thin cylinder of the scene's radius with the mass and inertia of Pinocchio's disk body, on a plane with frictional
contact (condim 3: no torsional friction, like pin_nh's two-row rolling constraint). Its
initial pose and twist are the disk frame's placement and velocity at pin_nh's consistent
initial state. It runs at several time steps, in two settings: MuJoCo's defaults (semi-implicit
Euler, pyramidal friction cones) and a tighter one (RK4, elliptic cones, noslip iterations).

Both simulators are scored with the same body-level measure against the same reference:
max over saved times of ‖log6(M_ref⁻¹ M)‖ (pose) and of the LOCAL twist error, plus the slip
velocity of the material point at the geometric contact point (for pin_nh that is its
constraint residual ‖B v + c‖) and MuJoCo's penetration of the ground.

Without mujoco the comparison is skipped with a message; with ``CI=true`` in the environment
a missing mujoco is an error, so that CI cannot skip it silently.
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


def _import_mujoco():
    try:
        import mujoco
    except ImportError:
        if os.environ.get("CI", "").lower() == "true":
            raise
        return None
    return mujoco


def disk_parameters(scene):
    """Radius, thickness, body joint, mass, CoM and inertia (joint frame) and axle of the disk.

    The thickness is r/1000: pin_nh's contact is the rim of the disk's mid-plane, and a thick
    MuJoCo cylinder would roll on the edge of its rim instead (2 cm, the URDF's collision
    cylinder, lowers the contact by (t/2) sin(lean) and changes the motion)."""
    from .constraints import RollingContact, joint_axis
    rolls = [c for c in scene.constraints if isinstance(c, RollingContact)]
    if len(rolls) != 1:
        raise InputError(f"the MuJoCo disk needs a scene with one rolling contact, {scene.name!r} has {len(rolls)}")
    con = rolls[0]
    model = scene.robot.model
    jid = scene.robot.joint_id(con.joint)
    for k in range(1, model.njoints):
        if k != jid and model.inertias[k].mass > 0:
            raise InputError(f"the MuJoCo disk is one free body: joint {model.names[k]!r} of {scene.name!r} "
                             "carries mass besides the disk")
    I = model.inertias[jid]
    thickness = 1e-3 * con.radius
    return {"radius": con.radius, "thickness": thickness, "joint": con.joint, "jid": jid, "mass": float(I.mass),
            "com": np.array(I.lever), "inertia": np.array(I.inertia), "axle": np.array(joint_axis(model.joints[jid]), float)}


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
    t = np.arange(k) * every * dt
    Ms, Vs, slip, pen = [], [], [], []
    r = p["radius"]
    for qp, qv in zip(qpos[:k], qvel[:k]):
        R = pin.Quaternion(qp[3], qp[4], qp[5], qp[6]).toRotationMatrix()
        M = pin.SE3(R, qp[:3].copy())
        Ms.append(M)
        Vs.append(np.concatenate([R.T @ qv[:3], qv[3:]]))
        dd = _down(R @ p["axle"])
        w = R @ qv[3:]
        vc = qv[:3] + np.cross(w, r * dd)   # material point at the geometric contact point
        slip.append(math.hypot(vc[0], vc[1]))
        pen.append(-(qp[2] + r * dd[2]))
    ok = bool(np.all(np.isfinite(qpos[:k])))
    return {"t": t, "M": Ms, "V": np.array(Vs), "slip": np.array(slip), "penetration": np.array(pen),
            "cpu_time_s": cpu, "wall_time_s": wall, "steps": n, "status": "ok" if ok else "diverged"}


def mujoco_disk_comparison(scene, header, reference, pin_points, quick=False, repeat=1):
    """Run MuJoCo on the scene's disk at several time steps and score it beside pin_nh
    (CPU time: the median over ``repeat`` runs, measured in this process)."""
    mujoco = _import_mujoco()
    if mujoco is None:
        return {"skipped": "mujoco is not installed (pip install 'pin_nh[bench]'); MuJoCo comparison skipped"}
    from .bench import body_placements
    p = disk_parameters(scene)
    model = scene.robot.model
    g = float(np.linalg.norm(model.gravity.linear))
    q0, v0 = np.array(header["q0"]), np.array(header["v0"])
    (M0,), V0 = body_placements(model, p["joint"], [q0], [v0])
    T, save_dt = header["T"], header["save_dt"]
    points = []
    for setting in SETTINGS:
        for dt in (DTS_QUICK if quick else DTS_FULL):
            runs = [run_mujoco(mujoco, p, M0, V0[0], T, dt, save_dt, setting, g=g) for _ in range(max(1, repeat))]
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
                "peer": "mujoco", "setting": setting, **SETTINGS[setting], "dt": dt, "steps": run["steps"],
                "status": run["status"] if finite else "diverged",
                "cpu_time_s": run["cpu_time_s"], "wall_time_s": run["wall_time_s"],
                "pose_error": float(np.nanmax(pose)), "twist_error": float(np.nanmax(twist)),
                "max_slip": float(np.nanmax(run["slip"])), "median_slip": float(np.nanmedian(run["slip"])),
                "max_penetration": float(np.nanmax(run["penetration"])),
                "series": {"t": run["t"][idx].tolist(), "pose_error": pose[idx].tolist(),
                           "slip": run["slip"][idx].tolist()}})
    return {"scene": scene.name, "version": mujoco.__version__, "body_joint": p["joint"],
            "model": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in p.items() if k != "jid"},
            "friction": 1.0, "settings": SETTINGS, "points": points,
            "comparison": compare(points, pin_points)}


def _summary(p):
    return None if p is None else {"line": p["line"], "dt": p["dt"], "rtol": p["rtol"], "cpu_time_s": p["cpu_time_s"],
                                   "pose_error": p["pose_error"], "max_residual": p["max_residual"]}


def compare(peer_points, pin_points):
    """For each MuJoCo run: the cheapest pin_nh run reaching the same pose error (any method,
    and fixed-step only), which is faster; and the smallest error each reaches."""
    ok_pin = [p for p in pin_points if p["status"] == "ok" and "pose_error" in p]
    rows = []
    for m in peer_points:
        row = {"setting": m["setting"], "dt": m["dt"], "pose_error": m["pose_error"], "cpu_time_s": m["cpu_time_s"],
               "lost": bool(m["pose_error"] >= LOST)}
        for key, fixed in (("pin_nh", False), ("pin_nh_fixed_step", True)):
            if row["lost"]:
                row[key], row[f"mujoco_faster_than_{key}"] = None, None
                continue
            cand = [p for p in ok_pin if p["pose_error"] <= m["pose_error"] and not (fixed and p["rtol"] is not None)]
            best = min(cand, key=lambda p: p["cpu_time_s"]) if cand and m["status"] == "ok" else None
            row[key] = _summary(best)
            row[f"mujoco_faster_than_{key}"] = None if best is None else bool(m["cpu_time_s"] < best["cpu_time_s"])
        rows.append(row)
    ok_peer = [m for m in peer_points if m["status"] == "ok"]
    return {"rows": rows,
            "mujoco_best_pose_error": min((m["pose_error"] for m in ok_peer), default=None),
            "pin_nh_best_pose_error": min((p["pose_error"] for p in ok_pin), default=None)}


def markdown_section(peers, results):
    """The report's MuJoCo section."""
    m = peers.get("mujoco")
    if m is None:
        return []
    out = ["## MuJoCo on the rolling disk", ""]
    if "skipped" in m:
        return out + [f"Skipped: {m['skipped']}.", ""]
    mod = m["model"]
    out += [f"MuJoCo {m['version']}: the {m['scene']} disk as one free body (cylinder r = {mod['radius']:g} m, "
            f"thickness {mod['thickness']:g} m, m = {mod['mass']:g} kg, the same inertia and initial state), "
            f"plane contact with friction {m['friction']:g}, condim 3. Scored like pin_nh with the pose error "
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
                who = "MuJoCo faster" if r[f"mujoco_faster_than_{key}"] else "pin_nh faster"
                cells += [f"{b['line']} ({step}): {b['pose_error']:.2e}", f"{b['cpu_time_s']:.3f} ({who})"]
        out.append(f"| {p['setting']} | {p['dt']:g} | {p['cpu_time_s']:.3f} | {p['pose_error']:.2e} | "
                   f"{p['twist_error']:.2e} | {p['max_slip']:.2e} | {p['median_slip']:.2e} | "
                   f"{p['max_penetration']:.2e} | " + " | ".join(cells) + " |")
    c = m["comparison"]
    out += ["", f"Smallest pose error reached: MuJoCo {c['mujoco_best_pose_error']:.2e}, "
            f"pin_nh {c['pin_nh_best_pose_error']:.2e}.", ""]
    return out
