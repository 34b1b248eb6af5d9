"""Cost per step of pin_nh's loop, measured against Pinocchio's own ABA in the same run.

    python benchmarks/cost_per_step.py [--out DIR] [--steps N] [--repeat R] [--profile]

Prints (medians over R repeats, CPU time by ``time.process_time``):

1. rolling_wheel, AB3 + velocity correction (mass metric, Eq. 14/16): loop cost per step
   divided by one bare ``pin.aba`` call on the same model (target <= 6);
2. the velocity-correction overhead: AB3 step with it / AB3 step without it (target <= 1.2);
3. per-step time of AB3 + velocity correction against nv for every built-in scene, and for
   scenes with locked joints also the full model (``lock_joints`` removed: those joints move
   freely, unactuated; only the cost matters here), saving every 100th state, written as
   ``cost_vs_nv.png`` and ``cost_per_step.json`` into DIR;
4. with ``--profile``, the top entries of a cProfile of the wheel's loop.

``OMP_NUM_THREADS`` is set to 1 unless already set: ``process_time`` counts every thread, and
Eigen's OpenMP products on a shared two-core machine would time the machine, not pin_nh.
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")   # one thread, as in every timing here (before pinocchio loads)

import argparse  # noqa: E402 - after the thread setting
import cProfile
import io
import json
import pstats
import statistics
import time
import tomllib
from pathlib import Path

import numpy as np
import pinocchio as pin

from pin_nh.scene import builtin_scenes, get_scene, load_scene
from pin_nh.simulate import simulate


def aba_time(model, q, v, tau, calls=20000, repeat=7):
    """Median CPU time of one bare ``pin.aba`` call (Python binding included)."""
    data = model.createData()
    out = []
    for _ in range(repeat):
        t0 = time.process_time()
        for _ in range(calls):
            pin.aba(model, data, q, v, tau)
        out.append((time.process_time() - t0) / calls)
    return statistics.median(out)


def step_time(scene, steps, repeat, dt, stabilizer="velocity_correction", save_every=1):
    """Median CPU time per step of simulate()'s loop (``cpu_time_s / steps``)."""
    out = []
    for _ in range(repeat):
        system = scene.system()
        tr = simulate(system, scene.q0, scene.v0, T=steps * dt, dt=dt, integrator="ab3", stabilizer=stabilizer,
                      save_every=save_every, scene=scene.name)
        if tr.status != "ok":
            raise RuntimeError(f"{scene.name}: {tr.message}")
        out.append(tr.summary["cpu_time_s"] / tr.summary["steps"])
    return statistics.median(out)


def full_variant(name, path):
    """The scene with its locked joints unlocked (None if it locks none)."""
    doc = tomllib.loads(Path(path).read_text())
    if not doc.get("robot", {}).get("lock_joints"):
        return None
    doc["robot"] = dict(doc["robot"], lock_joints=[])
    doc["name"] = f"{name} (full)"
    return load_scene(doc, name=f"{name}_full")


def profile_wheel(steps, top=15):
    scene = get_scene("rolling_wheel")
    system = scene.system()
    pr = cProfile.Profile()
    pr.enable()
    simulate(system, scene.q0, scene.v0, T=steps * 0.01, dt=0.01, integrator="ab3",
             stabilizer="velocity_correction")
    pr.disable()
    s = io.StringIO()
    pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(top)
    pstats.Stats(pr, stream=s).sort_stats("cumulative").print_stats(top)
    return s.getvalue()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="bench", help="folder for cost_vs_nv.png and cost_per_step.json")
    ap.add_argument("--steps", type=int, default=4000, help="steps per timed run (default 4000)")
    ap.add_argument("--repeat", type=int, default=5, help="timed repeats, the median is kept (default 5)")
    ap.add_argument("--profile", action="store_true", help="also print a cProfile of the wheel's loop")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    wheel = get_scene("rolling_wheel")
    m = wheel.robot.model
    tau = np.array([2.0, 0.5, 0.3, 0.1])
    t_aba = aba_time(m, wheel.q0, wheel.v0, tau, repeat=a.repeat)
    t_vc = step_time(wheel, a.steps, a.repeat, 0.01)
    t_vc_sparse = step_time(wheel, a.steps, a.repeat, 0.01, save_every=100)
    t_none = step_time(wheel, a.steps, a.repeat, 0.01, stabilizer="none")
    t_none_sparse = step_time(wheel, a.steps, a.repeat, 0.01, stabilizer="none", save_every=100)
    res = {"aba_s": t_aba, "ab3_vc_step_s": t_vc, "ab3_vc_step_save_every_100_s": t_vc_sparse,
           "ab3_none_step_s": t_none, "ab3_none_step_save_every_100_s": t_none_sparse,
           "ratio_step_over_aba": t_vc / t_aba, "ratio_step_over_aba_save_every_100": t_vc_sparse / t_aba,
           "vc_overhead": t_vc / t_none, "vc_overhead_save_every_100": t_vc_sparse / t_none_sparse}
    print(f"rolling_wheel: one bare pin.aba call {t_aba * 1e6:.2f} us")
    print(f"  AB3 + velocity correction: {t_vc * 1e6:.1f} us/step (saving every step), "
          f"{t_vc_sparse * 1e6:.1f} us/step (every 100th)")
    print(f"  AB3 alone:                 {t_none * 1e6:.1f} us/step, {t_none_sparse * 1e6:.1f} us/step")
    print(f"  loop cost per step / aba:  {res['ratio_step_over_aba']:.1f} "
          f"({res['ratio_step_over_aba_save_every_100']:.1f} saving every 100th)   target <= 6")
    print(f"  velocity-correction overhead: {res['vc_overhead']:.2f} "
          f"({res['vc_overhead_save_every_100']:.2f} saving every 100th)   target <= 1.2")

    rows = []
    for name, path in builtin_scenes().items():
        variants = [get_scene(name)]
        try:
            full = full_variant(name, path)
        except Exception as exc:  # noqa: BLE001 - reported, the other scenes go on
            print(f"  {name}: full model not built ({exc})")
            full = None
        if full is not None:
            variants.append(full)
        for sc in variants:
            try:
                dt = min(0.01, float(sc.settings["dt"]))
                n = max(200, a.steps // 4)
                t_step = step_time(sc, n, max(1, a.repeat // 2), dt, save_every=100)
                tau = np.zeros(sc.robot.nv)
                t_a = aba_time(sc.robot.model, sc.q0, sc.v0, tau, calls=5000, repeat=3)
            except Exception as exc:  # noqa: BLE001 - a scene that cannot run is reported, not fatal
                print(f"  {sc.name}: not timed ({exc})")
                continue
            rows.append({"scene": sc.name, "nv": sc.robot.nv, "rows": sum(c.rows for c in sc.constraints),
                         "step_s": t_step, "aba_s": t_a, "ratio": t_step / t_a})
            print(f"  {sc.name:24s} nv={sc.robot.nv:3d}  {t_step * 1e6:8.1f} us/step  aba {t_a * 1e6:6.2f} us  "
                  f"ratio {t_step / t_a:5.1f}")
    res["scenes"] = rows
    (out / "cost_per_step.json").write_text(json.dumps(res, indent=1) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5))
    rows = sorted(rows, key=lambda r: r["nv"])
    ax.loglog([r["nv"] for r in rows], [r["step_s"] * 1e6 for r in rows], "o", label="AB3 + velocity correction, per step")
    ax.loglog([r["nv"] for r in rows], [r["aba_s"] * 1e6 for r in rows], "s", label="one bare pin.aba call")
    for r in rows:
        ax.annotate(r["scene"], (r["nv"], r["step_s"] * 1e6), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("nv")
    ax.set_ylabel("CPU time [µs]")
    ax.set_title("pin_nh cost per step against model size")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "cost_vs_nv.png", dpi=100)
    print(f"wrote {out / 'cost_per_step.json'} and {out / 'cost_vs_nv.png'}")
    if a.profile:
        print(profile_wheel(a.steps))


if __name__ == "__main__":
    main()
