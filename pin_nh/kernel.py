"""The compiled per-step kernel, when it is there.

``pin_nh._kernel`` (C++, built at install from ``pin_nh/_kernel.cpp`` against the ``pin`` wheel's
Pinocchio) fuses what one right-hand side (Eq. 1-2, Eq. 3) and one mass-metric velocity
projection (Eq. 14/16) of a :class:`~pin_nh.dynamics.ConstrainedSystem` do: the kinematics,
B and the drift of rolling and skate contacts, and Pinocchio's KKT / impulse solves, in one C++
call each. It writes into the system's own ``data``, ``B`` and ``drift``, so the rest of pin_nh
sees the same state either way; the Python implementation in :mod:`pin_nh.constraints` is the
reference and the tests compare both.

A system uses it when every constraint is a :class:`~pin_nh.constraints.RollingContact` or a
:class:`~pin_nh.constraints.SkateContact` on fixed ground, and the kernel was built against the
Pinocchio and eigenpy versions that are loaded, from the ``_kernel.cpp`` installed beside this file. ``PIN_NH_KERNEL=python`` in the environment (or
``ConstrainedSystem(..., kernel="python")``) forces the Python path; ``kernel="compiled"`` makes
its absence an error.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
from pathlib import Path

import eigenpy
import pinocchio as pin

from .errors import InputError

CHOICES = ("auto", "compiled", "python")

if importlib.util.find_spec(f"{__package__}._kernel") is None:
    _kernel = None
    _why = ("pin_nh._kernel is not built (no C++ compiler when pin_nh was installed, or its build failed: "
            "`pip install -v` shows why); install g++ (Debian: apt-get install g++) and reinstall pin_nh")
else:
    try:
        from . import _kernel
    except ImportError as exc:
        _kernel = None
        _why = f"pin_nh._kernel cannot be loaded ({exc}); reinstall pin_nh to rebuild it"
def mismatch(module, source: Path) -> str:
    """Why a built kernel ``module`` must not be used ('' if it may): built from another
    ``_kernel.cpp`` than ``source`` (an editable install not rebuilt after an update), or for
    other Pinocchio / eigenpy versions than the loaded ones."""
    if source.is_file() and hashlib.sha256(source.read_bytes()).hexdigest() != getattr(module, "source_sha256", None):
        return "pin_nh._kernel was built from another version of _kernel.cpp; reinstall pin_nh to rebuild it"
    if (module.pinocchio_version, module.eigenpy_version) != (pin.__version__, eigenpy.__version__):
        return (f"pin_nh._kernel was built for pinocchio {module.pinocchio_version} / eigenpy "
                f"{module.eigenpy_version} but {pin.__version__} / {eigenpy.__version__} are loaded; "
                "reinstall pin_nh to rebuild it")
    return ""


if _kernel is not None:
    _why = mismatch(_kernel, Path(__file__).with_name("_kernel.cpp"))
    if _why:
        _kernel = None


def available() -> bool:
    """True when the compiled kernel is built and matches the loaded Pinocchio."""
    return _kernel is not None


def status() -> str:
    """'compiled', or why the Python path is used."""
    return "compiled" if _kernel is not None else _why


def _spec(constraint):
    """The kernel's description of a constraint, or None if the kernel does not cover it."""
    from .constraints import RollingContact, SkateContact

    if type(constraint) is RollingContact:
        return ("rolling", constraint.jid, constraint.iv, constraint.radius, constraint.normal)
    if type(constraint) is SkateContact and not constraint.rheonomic:
        return ("skate", constraint.fid, [float(x) for x in constraint.direction])
    return None


def make_kernel(system, choice="auto"):
    """``(kernel, note)``: a kernel bound to ``system`` (its model, data, B and drift buffers) and
    "compiled", or None and why the Python path is used. ``choice``: "auto" (the kernel when it
    applies), "compiled" (an error when it does not), "python"."""
    if choice not in CHOICES:
        raise InputError(f"kernel must be one of {', '.join(CHOICES)}, got {choice!r}")
    if choice == "python":
        return None, "python path chosen (kernel='python')"
    if choice == "auto" and os.environ.get("PIN_NH_KERNEL", "auto") == "python":
        return None, "python path chosen (PIN_NH_KERNEL=python)"
    if system.m == 0:
        return None, "no constraints (one pin.aba per right-hand side)"
    specs = [_spec(c) for c in system.constraints]
    missing = [c.describe() for c, s in zip(system.constraints, specs) if s is None]
    reason = (f"the compiled kernel covers rolling and fixed-ground skate contacts, not {', '.join(missing)}"
              if missing else _why if _kernel is None else "")
    if reason:
        if choice == "compiled":
            raise InputError(f"kernel='compiled': {reason}")
        return None, reason
    return _kernel.Kernel(system.model, system.data, system.B, system.drift, specs), "compiled"
