"""PNG plots of a trajectory: constraint residual, energy balance, ground path."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_run(traj, system, out_dir, title="") -> list[Path]:
    """Write residual.png, energy.png and path.png into ``out_dir``; return their paths."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    fig, ax = plt.subplots(figsize=(7, 4))
    r = np.maximum(traj.constraint_residual, 1e-18)
    ax.semilogy(traj.t, r, lw=1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖B v + c‖₂")
    ax.set_title(f"{title} constraint residual".strip())
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    paths.append(out / "residual.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(traj.t, traj.energy, label="H = T + U", lw=1)
    ax.plot(traj.t, traj.energy[0] + traj.work, "--", label="H0 + W", lw=1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("energy [J]")
    ax.legend()
    ax.set_title(f"{title} energy balance".strip())
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    paths.append(out / "energy.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    traces = contact_traces(system, traj)
    fig, ax = plt.subplots(figsize=(6, 6))
    for name, pts in traces.items():
        ax.plot(pts[:, 0], pts[:, 1], lw=1, label=name)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if traces:
        ax.legend(fontsize=8)
    ax.set_title(f"{title} ground path of the contacts".strip())
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    paths.append(out / "path.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def contact_traces(system, traj) -> dict:
    """Contact point positions over the saved states, by constraint name (N x 3 each)."""
    names = [c.name for c in system.constraints]
    rows = {n: [] for n in names}
    for q in traj.q:
        pin.forwardKinematics(system.model, system.data, q)
        for con in system.constraints:
            p = con.point(system.model, system.data)
            if p is not None:
                rows[con.name].append(np.array(p, dtype=float))
    return {n: np.array(v) for n, v in rows.items() if v}
