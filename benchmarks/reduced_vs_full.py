"""Model only what a scene needs: TIAGo's base with the rest locked away, against the full model.

Both runs drive the same 10 s manoeuvre of the ``tiago_base`` scene (its torques, integrator,
step and stabilizer):

* reduced: the scene as it is, torso/arm/hand/head removed by ``pin.buildReducedModel``
  (nv = 5);
* full: all 51 velocities simulated, the same 46 joints held still by a velocity constraint
  whose rows select their velocities (v_j = 0, constant B, zero drift), next to the same two
  rolling wheels. A user constraint keeps this one on the Python path; the reduced model is
  timed on both paths (``reduced`` with the compiled kernel, ``reduced-py`` without), so the
  like-for-like ratio (reduced-py / full) and what the kernel adds are both printed.

Printed: nv, constraint rows and rank of each, the median wall time per step over a few
repeats (the whole ``simulate`` loop: right-hand sides, Eq. 16 projection, saving) and its
ratio, and the largest difference of the base path (x, y, yaw) and of the wheel angles
between the two. ``--save-every`` sets how often states are saved (and their residual,
energy and condition numbers evaluated); the default 1 is what ``pin-nh run`` does.

    python benchmarks/reduced_vs_full.py [--repeats 5] [--T 10] [--save-every 1]

OpenMP: Pinocchio's Eigen runs the larger matrix products of the full model's KKT system
(49 kept rows) on several threads; on a busy two-core machine one ``forwardDynamics`` call
then takes 10-30 ms instead of ~70 us. The script sets ``OMP_NUM_THREADS=1`` unless it is
already set (``OMP_NUM_THREADS=2 python benchmarks/reduced_vs_full.py`` measures the
multi-threaded case); the value used is printed.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")   # before pinocchio loads its OpenMP runtime

import argparse  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

from pin_nh import get_scene, simulate  # noqa: E402
from pin_nh.constraints import RollingContact, VelocityConstraint  # noqa: E402
from pin_nh.dynamics import ConstrainedSystem  # noqa: E402
from pin_nh.expressions import compile_expression  # noqa: E402
from pin_nh.model import Robot, full_configuration  # noqa: E402


def full_system(scene):
    """The full TIAGo model with the scene's locked joints held by v_j = 0 rows."""
    red = scene.robot
    full = Robot(red.urdf_path, root_joint=red.root_joint, package_dirs=red.package_dirs[:-2])
    m = full.model
    sel = np.zeros((len(red.lock_joints), m.nv))
    for i, name in enumerate(red.lock_joints):
        sel[i, full.v_slice(name).start] = 1.0
    zero = np.zeros(len(red.lock_joints))
    hold = VelocityConstraint(full, B=lambda q, t: sel, drift=lambda q, v, t: zero, name="locked_joints")
    rolling = [RollingContact(full, c.joint, c.radius) for c in scene.constraints]
    funcs = [(full.v_slice(j).start, compile_expression(e)) for j, e in scene.torque_exprs.items()]
    tau = np.zeros(m.nv)

    def forces(t, q, v):
        for i, f in funcs:
            tau[i] = f(t)
        return tau

    q0 = full_configuration(red, scene.q0)
    v0 = np.zeros(m.nv)
    for name in red.joint_names():
        v0[full.v_slice(name)] = scene.v0[red.v_slice(name)]
    return ConstrainedSystem(full, rolling + [hold], forces), q0, v0


def base_path(robot, traj):
    """x, y, unwrapped yaw of the planar root and the wheel angles, per saved state."""
    q = traj.q
    yaw = np.unwrap(np.arctan2(q[:, 3], q[:, 2]))
    wheels = []
    for name in ("wheel_left_joint", "wheel_right_joint"):
        s = robot.q_slice(name)
        wheels.append(np.unwrap(np.arctan2(q[:, s.start + 1], q[:, s.start])))
    return np.column_stack([q[:, 0], q[:, 1], yaw]), np.column_stack(wheels)


def timed(system, q0, v0, st, T, save_every):
    traj = simulate(system, q0, v0, T=T, dt=st["dt"], integrator=st["integrator"], stabilizer=st["stabilizer"],
                    gamma=st["gamma"], metric=st["metric"], energy=st["energy"], save_every=save_every,
                    max_condition=math.inf, scene="tiago_base")
    if traj.status != "ok":
        raise SystemExit(f"run failed: {traj.message}")
    return traj, traj.summary["wall_time_s"] / traj.summary["steps"]


def kernel_times(system, traj, states=11, n=5):
    """Median over ``states`` saved states (spread over the run) of the median wall time [us]
    of ``n`` calls of each per-step kernel."""
    out = {}
    for i in np.linspace(0, len(traj) - 1, states).astype(int):
        for k, val in _kernel_times(system, traj.q[i], traj.v[i], n).items():
            out.setdefault(k, []).append(val)
    return {k: statistics.median(v) for k, v in out.items()}, {k: max(v) for k, v in out.items()}


def _kernel_times(system, q, v, n):
    m, d = system.model, system.data
    system.select_rows(0.0, q)
    system.rhs(0.0, q, v)
    B, _, drift = system._kept()
    tau = np.zeros(m.nv)

    def med(f):
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t0)
        return 1e6 * statistics.median(ts)

    pin.computeAllTerms(m, d, q, v)
    return {"computeAllTerms": med(lambda: pin.computeAllTerms(m, d, q, v)),
            "forwardDynamics (KKT)": med(lambda: pin.forwardDynamics(m, d, tau, B, drift, 0.0)),
            "rhs": med(lambda: system.rhs(0.0, q, v)),
            "project (Eq. 16)": med(lambda: system.project(0.0, q, v, "mass"))}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--T", type=float, default=10.0)
    p.add_argument("--save-every", type=int, default=1)
    args = p.parse_args(argv)

    t0 = time.perf_counter()
    scene = get_scene("tiago_base")
    load_reduced = time.perf_counter() - t0
    red = scene.system()
    t0 = time.perf_counter()
    full, q0f, v0f = full_system(scene)
    load_full = time.perf_counter() - t0
    st = scene.settings

    times = {"reduced": [], "reduced-py": [], "full": []}
    trajs = {}
    for _ in range(args.repeats):      # interleaved, so that machine load hits all alike
        trajs["reduced"], dt_r = timed(scene.system(), scene.q0, scene.v0, st, args.T, args.save_every)
        trajs["reduced-py"], dt_p = timed(scene.system(kernel="python"), scene.q0, scene.v0, st, args.T,
                                          args.save_every)
        trajs["full"], dt_f = timed(full_system(scene)[0], q0f, v0f, st, args.T, args.save_every)
        times["reduced"].append(dt_r)
        times["reduced-py"].append(dt_p)
        times["full"].append(dt_f)

    med = {k: statistics.median(v) for k, v in times.items()}
    base_r, wheels_r = base_path(scene.robot, trajs["reduced"])
    base_f, wheels_f = base_path(full.robot, trajs["full"])
    d_base = np.abs(base_r - base_f).max(axis=0)
    d_wheels = np.abs(wheels_r - wheels_f).max()
    lock_v = np.concatenate([trajs["full"].v[:, full.robot.v_slice(n)] for n in scene.robot.lock_joints], axis=1)
    s_r, s_p, s_f = trajs["reduced"].summary, trajs["reduced-py"].summary, trajs["full"].summary

    print(f"TIAGo, scene tiago_base: {st['integrator']} dt={st['dt']:g} T={args.T:g} {st['stabilizer']} "
          f"(metric {st['metric']}), save_every={args.save_every}, {args.repeats} repeats (interleaved), "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}")
    print(f"{'model':10s} {'nv':>3s} {'rows':>4s} {'rank':>4s} {'load [s]':>9s} {'median us/step':>15s} "
          f"{'min':>8s} {'max':>8s} {'max residual':>13s}  path")
    for k, s, load in (("reduced", s_r, load_reduced), ("reduced-py", s_p, load_reduced), ("full", s_f, load_full)):
        ts = times[k]
        print(f"{k:10s} {s['nv']:3d} {s['constraint_rows']:4d} {s['constraint_rank']:4d} {load:9.3f} "
              f"{1e6 * med[k]:15.1f} {1e6 * min(ts):8.1f} {1e6 * max(ts):8.1f} {s['max_constraint_residual']:13.2e}"
              f"  {s['kernel']}")
    print(f"speed-up reduced vs full (median per step): {med['full'] / med['reduced-py']:.2f}x on the same (Python) "
          f"path, {med['full'] / med['reduced']:.2f}x with the compiled kernel on the reduced model  (target >= 5x)")
    print(f"base path difference over {len(trajs['reduced'])} saved states: |dx| {d_base[0]:.2e}  |dy| {d_base[1]:.2e}  "
          f"|dyaw| {d_base[2]:.2e}  (target <= 1e-9); wheel angles {d_wheels:.2e}")
    print(f"full model: largest locked-joint velocity {np.abs(lock_v).max():.2e}; "
          f"base travelled {np.hypot(*base_r[-1, :2]):.3f} m, turned {base_r[-1, 2]:.3f} rad")
    kr, kr_max = kernel_times(scene.system(), trajs["reduced"])
    kf, kf_max = kernel_times(full, trajs["full"])
    print("per call, median over 11 saved states [us] (reduced / full; slowest state in brackets):")
    for k in kr:
        print(f"  {k:22s} {kr[k]:9.1f} ({kr_max[k]:.1f}) / {kf[k]:9.1f} ({kf_max[k]:.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
