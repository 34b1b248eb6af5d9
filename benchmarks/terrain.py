"""Rolling on terrain: a braked robot on a ramp beside MuJoCo, and the cost of a heightfield.

    python benchmarks/terrain.py --out benchmarks/results        # writes terrain.md there

1. The differential-drive robot (free-flyer root) stands on a 10° ramp with its drive wheels held
   at zero speed by velocity servos (the caster free). pin_nh's exact constraints hold it; the
   same robot in MuJoCo (its URDF imported, the wheels held by velocity actuators, MuJoCo's
   soft contacts) creeps down. Both run 60 s; reported: how far the base moved.
2. The same robot driving straight across a heightfield (bumps across its path) and on flat
   ground: the constraint residual and the cost per step (median of repeats, interleaved).
"""
from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

import pin_nh

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "diff_drive" / "diff_drive.urdf"
SLOPE_DEG = 10.0
CONTACTS = [{"type": "rolling", "joint": j} for j in ("wheel_left_joint", "wheel_right_joint", "caster_wheel_joint")]


def braked_on_ramp(T=60.0, dt=0.005):
    """pin_nh: (base displacement after T [m], max residual, max |gap|)."""
    a = math.radians(SLOPE_DEG)
    doc = {"robot": {"builtin": "diff_drive", "root_joint": "freeflyer"},
           "ground": {"type": "plane", "point": [0.0, 0.0, 0.0], "normal": [math.sin(a), 0.0, math.cos(a)]},
           "contacts": CONTACTS,
           "initial": {"root": [0.0, 0.0, 0.0, 0.0, a, 0.0], "q": {"caster_swivel_joint": 0.0}},
           "inputs": {"velocity": {"wheel_left_joint": "0", "wheel_right_joint": "0"}},
           "integrator": {"method": "ab3", "dt": dt, "T": T, "save_every": 200}}
    scene = pin_nh.load_scene(doc)
    system = scene.system()
    traj = scene.run(system=system)
    gaps = max(np.abs(system.contact_heights(t, q)).max() for t, q in zip(traj.t, traj.q))
    moved = np.linalg.norm(traj.q[:, :3] - traj.q[0, :3], axis=1).max()
    return traj.status, float(moved), float(traj.constraint_residual.max()), float(gaps)


def mujoco_on_ramp(T=60.0, dt=0.002, settle=1.0, kv=50.0):
    """MuJoCo: (base displacement over T after ``settle`` s [m], along the fall line [m])."""
    import mujoco
    spec = mujoco.MjSpec.from_file(str(URDF))
    spec.option.timestep = dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST   # stable with velocity actuators
    base = spec.worldbody.first_body()
    base.add_freejoint()
    a = math.radians(SLOPE_DEG)
    R = pin.utils.rotate("y", a)
    quat = pin.Quaternion(R).coeffs()          # x y z w
    base.quat = [quat[3], quat[0], quat[1], quat[2]]
    base.pos = [0.0, 0.0, 0.002]
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], quat=base.quat, friction=[1, 0.005, 1e-4])
    for j in ("wheel_left_joint", "wheel_right_joint"):
        spec.add_actuator(target=j, trntype=mujoco.mjtTrn.mjTRN_JOINT, gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                          biastype=mujoco.mjtBias.mjBIAS_AFFINE, gainprm=[kv] + [0] * 9, biasprm=[0, 0, -kv] + [0] * 7)
    m = spec.compile()
    d = mujoco.MjData(m)
    for _ in range(int(round(settle / dt))):
        mujoco.mj_step(m, d)
    p0 = d.qpos[:3].copy()
    for _ in range(int(round(T / dt))):
        mujoco.mj_step(m, d)
    dp = d.qpos[:3] - p0
    fall = np.array([math.cos(a), 0.0, -math.sin(a)])
    return float(np.linalg.norm(dp)), float(dp @ fall)


def driving_scenes(folder):
    """(flat scene, heightfield scene) of the robot driving straight across bumps along x."""
    xs, ys = np.linspace(-1.0, 9.0, 51), np.linspace(-3.0, 3.0, 31)
    X, _ = np.meshgrid(xs, ys)
    np.save(folder / "bumps.npy", 0.02 * np.sin(1.3 * X) + 0.01 * np.cos(2.7 * X))
    doc = {"robot": {"builtin": "diff_drive", "root_joint": "freeflyer"}, "contacts": CONTACTS,
           "initial": {"root": [0.0, 0.0, 0.05, 0.0, 0.0, 0.0], "q": {"caster_swivel_joint": 0.0}},
           "inputs": {"velocity": {"wheel_left_joint": "5*min(t, 1)", "wheel_right_joint": "5*min(t, 1)"}},
           "integrator": {"method": "ab3", "dt": 0.005, "T": 4.0}}
    hf = dict(doc, ground={"type": "heightfield", "file": "bumps.npy", "size": [10.0, 6.0], "origin": [-1.0, -3.0]})
    return pin_nh.load_scene(doc, base=folder), pin_nh.load_scene(hf, base=folder)


def cost_per_step(repeat=7):
    """{label: (µs per step median, max residual, status, backend note)} for flat / heightfield."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        flat, hf = driving_scenes(Path(tmp))
        runs = {"flat": (flat, "auto"), "heightfield": (hf, "auto")}
        times = {k: [] for k in runs}
        for _ in range(repeat):
            for label, (scene, kernel) in runs.items():
                system = scene.system(kernel=kernel)
                t0 = time.process_time()
                traj = scene.run(system=system)
                times[label].append((time.process_time() - t0) / traj.summary["steps"])
                out[label] = (traj.constraint_residual.max(), traj.status, system.kernel_note)
        return {k: (1e6 * statistics.median(times[k]),) + out[k] for k in runs}


def report(out_dir, repeat=7):
    out = Path(out_dir) / "terrain.md"
    out.parent.mkdir(parents=True, exist_ok=True)     # before the runs: a bad --out fails at once
    lines = ["# Terrain: a braked robot on a ramp, a heightfield's cost", "",
             "Written by `python benchmarks/terrain.py`; one run on the machine at hand.", ""]
    status, moved, res, gap = braked_on_ramp()
    lines += [f"## Braked on a {SLOPE_DEG:g}° ramp for 60 s (drive wheels held at zero speed)", "",
              "| simulator | base moved [m] | notes |", "|---|---|---|",
              f"| pin_nh (exact constraints, AB3 dt 0.005) | {moved:.3g} | status {status}, residual ≤ {res:.2g}, "
              f"contact gap ≤ {gap:.2g} m |"]
    try:
        dist, fall = mujoco_on_ramp()
        lines.append(f"| MuJoCo {__import__('mujoco').__version__} (soft contacts, velocity actuators kv = 50, "
                     f"implicitfast, dt 0.002) | {dist:.3g} | {fall:.3g} m down the fall line after 1 s settling |")
    except ImportError as exc:
        lines.append(f"| MuJoCo | – | not installed ({exc}) |")
    lines += ["", "## Driving straight across a heightfield (4 s, AB3 dt 0.005)", "",
              "| ground | µs per step | max residual | status | backend |", "|---|---|---|---|---|"]
    costs = cost_per_step(repeat)
    for label, (us, r, st, note) in costs.items():
        lines.append(f"| {label} | {us:.0f} | {r:.2g} | {st} | {'compiled' if note == 'compiled' else 'Python'} |")
    ratio = costs["heightfield"][0] / costs["flat"][0]
    lines += ["", f"Heightfield over flat ground, medians of {repeat} interleaved runs each: {ratio:.2f} "
              f"(target ≤ 1.5: {'met' if ratio <= 1.5 else 'NOT met'})."]
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(out.read_text())


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results")
    ap.add_argument("--repeat", type=int, default=7, help="interleaved runs per ground (median)")
    args = ap.parse_args()
    report(args.out, args.repeat)
