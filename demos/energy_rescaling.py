"""Energy rescaling (Eq. 5, 17b) on the paper's wheel: when it helps, and why not when driven.

For the driven wheel (u1 = 2 cos t, u2 = sin t) and the free wheel (no inputs, the paper's
Remark 2), AB3 and RK4 at h = 0.01, 0.005, 0.0025 over 20 s, all with the velocity correction
(Eq. 14/16):

* ``plain``    no rescaling;
* ``H0 + W``   rescaling to H0 + W, W integrated with the step (what ``--energy`` does);
* ``exact W``  rescaling to H0 + W(t) with the exact work from the closed form
  (``EnergyRescaling(work=...)``; a diagnostic: no simulation of a general system knows it);

and the errors, at T, of the plain run's H and W against the closed form. Errors are maxima over
the saved states of |q - q_ref| and |v - v_ref| against ``pin_nh.references.rolling_wheel``
(closed form + quadrature), independent of the code under test. Writes
``demos/energy_rescaling.md``.

    python demos/energy_rescaling.py       # about 20 s
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pin_nh import ConstrainedSystem, get_scene, simulate
from pin_nh.references import rolling_wheel, rolling_wheel_velocity
from pin_nh.stabilizers import EnergyRescaling

HERE = Path(__file__).resolve().parent
HS = (0.01, 0.005, 0.0025)
T = 20.0


def exact_work(t):
    """W(t) = T(t) - T(0) of the driven wheel (flat ground: U = 0, and H = H0 + W; M = I)."""
    v = rolling_wheel_velocity(np.array([0.0, t]))
    return 0.5 * (v[1] @ v[1] - v[0] @ v[0])


def exact_power(t):
    """τ·v of the driven wheel along the closed form (u2 = sin t on φ, u1 = 2 cos t on θ)."""
    v = rolling_wheel_velocity(np.atleast_1d(t))
    return np.sin(t) * v[:, 2] + 2.0 * np.cos(t) * v[:, 3]


def quadrature_error(integrator, h):
    """|W(T) - W_h(T)| when the exact power is integrated with the method's own weights: the part of
    the integrated work's error that is not inherited from the velocities (RK4: Simpson per step;
    AB3: its weights on step-start samples, exact first two steps)."""
    n = int(round(T / h))
    t = np.arange(n + 1) * h
    P = exact_power(t)
    if integrator == "rk4":
        W = np.sum(h / 6 * (P[:-1] + 4 * exact_power(t[:-1] + h / 2) + P[1:]))
    else:
        W = exact_work(2 * h) + np.sum(h * (23 * P[2:-1] - 16 * P[1:-2] + 5 * P[:-3]) / 12)
    return abs(W - exact_work(T))


def errors(t, q, v, reference):
    q_ref, v_ref = reference(t)
    return float(np.abs(q - q_ref).max()), float(np.abs(v - v_ref).max())


def driven(integrator, h):
    """Errors (q, v) of the three variants on the driven wheel, and the plain run's |δH(T)|, |δW(T)|."""
    scene = get_scene("rolling_wheel")
    se = int(round(0.1 / h))
    out = {}
    for label, energy in (("plain", False), ("H0 + W", True)):
        tr = scene.run(integrator=integrator, dt=h, T=T, energy=energy, save_every=se)
        out[label] = errors(tr.t, tr.q, tr.v, rolling_wheel)
        if not energy:
            W_exact = exact_work(T)
            H0 = tr.energy[0]
            out["dH"] = abs(tr.energy[-1] - (H0 + W_exact))
            out["dW"] = abs(tr.work[-1] - W_exact)
        else:
            out["energy_error"] = float(tr.energy_error.max())
    tr = simulate(scene.system(), scene.q0, scene.v0, T=T, dt=h, integrator=integrator, save_every=se,
                  stabilizer=lambda integ: EnergyRescaling(integ, work=exact_work))
    out["exact W"] = errors(tr.t, tr.q, tr.v, rolling_wheel)
    out["dW_quadrature"] = quadrature_error(integrator, h)
    return out


def free_wheel_reference(phi0, th, ph):
    def ref(t):
        phi = phi0 + ph * t
        q = np.stack([th / ph * (np.sin(phi) - math.sin(phi0)), -th / ph * (np.cos(phi) - math.cos(phi0)),
                      phi, th * t], axis=1)
        v = np.stack([np.cos(phi) * th, np.sin(phi) * th, np.full_like(t, ph), np.full_like(t, th)], axis=1)
        return q, v
    return ref


def free(integrator, h):
    """Errors (q, v) without and with rescaling on the free wheel (H = H0)."""
    scene = get_scene("rolling_wheel")
    system = ConstrainedSystem(scene.robot, scene.constraints)
    phi0, th, ph = -1.0, -0.5, 0.7
    v0 = [math.cos(phi0) * th, math.sin(phi0) * th, ph, th]
    ref = free_wheel_reference(phi0, th, ph)
    return {label: errors(*(lambda tr: (tr.t, tr.q, tr.v))(
        simulate(system, scene.q0, v0, T=T, dt=h, integrator=integrator, energy=energy,
                 save_every=int(round(0.1 / h)))), ref)
        for label, energy in (("plain", False), ("H0", True))}


def order(errs):
    return float(np.polyfit(np.log(HS), np.log(errs), 1)[0])


def main():
    lines = ["# Energy rescaling on the paper's wheel", "",
             "`python demos/energy_rescaling.py`. AB3 and RK4 with the velocity correction (mass metric), T = 20 s;",
             "errors are max |q - q_ref| / max |v - v_ref| over the saved states against the closed form",
             "(`pin_nh.references.rolling_wheel`).", ""]
    lines += ["## Driven wheel (u1 = 2 cos t, u2 = sin t)", "",
              "| integrator | h | plain q / v | rescaled to H0 + W q / v | rescaled to H0 + exact W q / v "
              "| plain run at T: abs(dH), abs(dW) (of which quadrature) | max abs(H - H0 - W), rescaled |",
              "|---|---|---|---|---|---|---|"]
    summary = {}
    for integ in ("ab3", "rk4"):
        rows = [driven(integ, h) for h in HS]
        for h, r in zip(HS, rows):
            f = lambda e: f"{e[0]:.2g} / {e[1]:.2g}"   # noqa: E731
            lines.append(f"| {integ} | {h:g} | {f(r['plain'])} | {f(r['H0 + W'])} | {f(r['exact W'])} "
                         f"| {r['dH']:.2g}, {r['dW']:.2g} ({r['dW_quadrature']:.1g}) | {r['energy_error']:.1e} |")
            print(lines[-1])
        summary[integ] = {k: order([r[k][0] for r in rows]) for k in ("plain", "H0 + W", "exact W")}
        summary[integ]["ratio"] = [r["H0 + W"][0] / r["plain"][0] for r in rows]
    lines += ["", "Observed orders of the configuration error: " + "; ".join(
        f"{i}: plain {s['plain']:.2f}, H0 + W {s['H0 + W']:.2f}, exact W {s['exact W']:.2f}" for i, s in summary.items())
        + ". Rescaled / plain configuration error: " + "; ".join(
        f"{i} " + ", ".join(f"{x:.0f}x" for x in s["ratio"]) for i, s in summary.items()) + ".", ""]
    lines += ["## Free wheel (no inputs: H = H0, the paper's Remark 2)", "",
              "| integrator | h | plain q / v | rescaled to H0 q / v |", "|---|---|---|---|"]
    for integ in ("ab3", "rk4"):
        for h in HS:
            r = free(integ, h)
            lines.append(f"| {integ} | {h:g} | {r['plain'][0]:.2g} / {r['plain'][1]:.2g} "
                         f"| {r['H0'][0]:.2g} / {r['H0'][1]:.2g} |")
            print(lines[-1])
    lines += ["", "## Reading", "",
              "* Rescaling always delivers what it promises: H = H0 + W to round-off, and the order of the",
              "  integrator.",
              "* On the driven wheel, rescaled to H0 + W, the trajectory gets worse (10-20x): the target is",
              "  only as good as W, and W = ∫ τ·v dt is integrated from the computed velocities, so it",
              "  accumulates their error over the whole run while H carries only the current one. In the",
              "  plain run abs(dW) at T is ten times abs(dH); the method's own quadrature of the exact power",
              "  accounts for a few per cent of it, the inherited velocity error for the rest. Rescaling then",
              "  moves H by that accumulated error, through one scale factor on every velocity component.",
              "* With the exact W as target (known here in closed form, not in a simulation) rescaling does",
              "  reduce the error, for AB3 and RK4 alike: the step is right, its driven-system target is not",
              "  available to any integrator at better accuracy than its own velocities.",
              "* On a conservative system (the target H0 is exact) rescaling reduces the AB3 error and leaves",
              "  RK4's where it is.", ""]
    (HERE / "energy_rescaling.md").write_text("\n".join(lines))
    print(f"wrote {HERE / 'energy_rescaling.md'}")


if __name__ == "__main__":
    main()
