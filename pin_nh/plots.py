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


def _finish(plt, fig, ax, path, title, xlabel, ylabel, legend=True):
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_run(traj, system, out_dir, title="") -> list[Path]:
    """Write residual.png, energy.png and path.png into ``out_dir``; return their paths."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    prefix = f"{title} " if title else ""
    paths = []

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(traj.t, np.maximum(traj.constraint_residual, 1e-18), lw=1)
    paths.append(_finish(plt, fig, ax, out / "residual.png", f"{prefix}constraint residual", "t [s]",
                         "‖B v + c‖₂ (zeros drawn at 1e-18)", legend=False))

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(traj.t, traj.energy, label="H = T + U", lw=1)
    ax.plot(traj.t, traj.energy[0] + traj.work, "--", label="H0 + W", lw=1)
    paths.append(_finish(plt, fig, ax, out / "energy.png", f"{prefix}energy balance", "t [s]", "energy [J]"))

    fig, ax = plt.subplots(figsize=(6, 6))
    for name, pts in contact_traces(system, traj).items():
        ax.plot(pts[:, 0], pts[:, 1], lw=1, label=name)
    ax.set_aspect("equal", adjustable="datalim")
    paths.append(_finish(plt, fig, ax, out / "path.png", f"{prefix}ground path of the contacts", "x [m]", "y [m]"))
    return paths


def contact_traces(system, traj) -> dict:
    """Contact point positions over the saved states, by constraint name (N x 3 each)."""
    model = system.model
    data = model.createData()          # not the system's: its kinematics stay as they are
    rows = {c.name: [] for c in system.constraints}
    for q in traj.q:
        pin.forwardKinematics(model, data, q)
        for con in system.constraints:
            p = con.point(model, data)
            if p is not None:
                rows[con.name].append(np.array(p, dtype=float))
    return {n: np.array(v) for n, v in rows.items() if v}
