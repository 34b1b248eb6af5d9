"""Reproduce Figs. 1 and 2 of the velocity-correction paper on the rolling wheel.

AB3 with an RK4 start, h = 0.01 s, T = 20 s, the paper's (inconsistent) initial state:
Fig. 1: Baumgarte, γ = 5 and γ = 50; Fig. 2: velocity correction (Eq. 14/16).
Writes demos/fig1_baumgarte.png and demos/fig2_velocity_correction.png and prints the key figures.

    python demos/paper_figures.py [--out demos]
"""
import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import pin_nh

p = argparse.ArgumentParser()
p.add_argument("--out", default=str(Path(__file__).parent))
args = p.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)
scene = pin_nh.get_scene("rolling_wheel")

runs = {
    "Baumgarte γ = 5": scene.run(stabilizer="baumgarte", gamma=5.0),
    "Baumgarte γ = 50": scene.run(stabilizer="baumgarte", gamma=50.0),
    "velocity correction": scene.run(stabilizer="velocity_correction"),
}
print("2-norm of the constraint error B q' (AB3 + RK4 start, h = 0.01, T = 20)")
print(f"{'method':22s} {'t = 0':>9s} {'band for t in [5, 20]':>26s} {'max after 1st step':>20s}")
for name, tr in runs.items():
    late = tr.constraint_residual[tr.t >= 5.0]
    print(f"{name:22s} {tr.constraint_residual[0]:9.3g} {late.min():12.3e} .. {late.max():10.3e} "
          f"{tr.constraint_residual[1:].max():20.3e}")



def save(fig, ax, title, name):
    ax.set_xlabel("time [s]")
    ax.set_ylabel("‖B q̇‖₂")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / name, dpi=110)
    return out / name


fig, ax = plt.subplots(figsize=(7, 4))
for name in ("Baumgarte γ = 5", "Baumgarte γ = 50"):
    tr = runs[name]
    ax.semilogy(tr.t, np.maximum(tr.constraint_residual, 1e-18), lw=1, label=name)
f1 = save(fig, ax, "Fig. 1 — constraint error, Baumgarte technique (AB3, h = 0.01)", "fig1_baumgarte.png")

fig, ax = plt.subplots(figsize=(7, 4))
tr = runs["velocity correction"]
r = tr.constraint_residual[1:]
nz = r > 0
ax.semilogy(tr.t[1:][nz], r[nz], ".", ms=2, color="C2", label="velocity correction (Eq. 14/16)")
ax.text(0.02, 0.04, f"{np.count_nonzero(~nz)} of {r.size} steps exactly 0 (not drawn)", transform=ax.transAxes)
ax.axhline(np.finfo(float).eps, color="k", ls=":", lw=1, label="machine epsilon")
ax.set_ylim(1e-19, 1e-13)
f2 = save(fig, ax, "Fig. 2 — constraint error, velocity correction (AB3, h = 0.01)", "fig2_velocity_correction.png")
print(f"wrote {f1} and {f2}")
