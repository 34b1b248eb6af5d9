"""Many independent runs at once: :func:`run_many` steps them in threads.

For sweeps, Monte Carlo and learning: the same robot with other parameters or initial states,
or other scenes. Each run goes through :func:`pin_nh.simulate.simulate` in a worker thread; the
compiled loop (:mod:`pin_nh.compiled_loop`) releases the GIL while it steps, so runs it covers
proceed in parallel on all cores. What it does not cover (the Python loop, a force function
called at every right-hand side) still runs, but holds the GIL while in Python and so gains
little from the threads. Each run needs its own :class:`~pin_nh.dynamics.ConstrainedSystem`
(its own Pinocchio ``Data``; the ``Model`` is only read and may be shared), which a scene's
:meth:`~pin_nh.scene.Scene.system` makes. A run's ``cpu_time_s`` is its own thread's CPU time.
"""
from __future__ import annotations

import concurrent.futures
import dataclasses
import inspect
import os
import time

from .config import RunConfig
from .errors import InputError, PinNhError
from .simulate import _clock, simulate


def _in_thread():
    _clock.fn = time.thread_time          # a run's CPU time: its thread's, not the process's


def thread_pool(threads):
    """A thread pool whose runs report their own thread's CPU time (run_many's, and the local
    executor's of ``pin-nh bench``)."""
    return concurrent.futures.ThreadPoolExecutor(max_workers=threads, initializer=_in_thread,
                                                 thread_name_prefix="pin_nh-run")


_SIMULATE_ARGS = list(inspect.signature(simulate).parameters)
_CONFIG_FIELDS = {f.name for f in dataclasses.fields(RunConfig)}


def _task(job):
    """What one job runs: a callable of no arguments, a scene's run, or simulate(**job); the
    job's settings checked here, before any job runs."""
    if callable(job):
        return job
    if not isinstance(job, dict):
        raise InputError(f"a job is a dict of simulate()'s arguments or a callable, got {type(job).__name__}")
    job = dict(job)
    scene = job.pop("scene", None)
    if scene is not None:
        if isinstance(scene, str):
            from .scene import get_scene
            scene = get_scene(scene)
        system = job.pop("system", None)
        scene.config(**job)                               # unknown or bad settings: refused now
        return lambda: scene.run(system=system or scene.system(), **job)
    if "system" not in job:
        raise InputError("a job needs a 'system' (with 'q0', 'v0', 'T', 'dt', ...) or a 'scene'")
    unknown = sorted(set(job) - set(_SIMULATE_ARGS))
    if unknown:
        raise InputError(f"unknown argument(s) {', '.join(map(repr, unknown))}; simulate() takes "
                         f"{', '.join(_SIMULATE_ARGS)}")
    missing = [k for k in ("q0", "v0", "T", "dt") if k not in job]
    if missing:
        raise InputError(f"missing {', '.join(map(repr, missing))} (simulate()'s required arguments)")
    RunConfig(**{k: v for k, v in job.items() if k in _CONFIG_FIELDS})   # bad values: refused now
    return lambda: simulate(**job)


def _tasks(jobs):
    """The jobs' tasks, every job checked before any runs: an error names the job."""
    out = []
    for i, job in enumerate(jobs):
        try:
            out.append(_task(job))
        except PinNhError as exc:
            raise type(exc)(f"job {i}: {exc}") from None
    return out


def run_many(jobs, threads=None, progress=False):
    """Run ``jobs`` in ``threads`` worker threads (default: the number of cores); the results
    (Trajectories) in the order of ``jobs``, each identical to the same run made alone.

    A job is a dict of :func:`~pin_nh.simulate.simulate`'s arguments (``system``, ``q0``, ``v0``,
    ``T``, ``dt``, ...); or ``{"scene": scene or name, **overrides}`` for ``Scene.run`` on a fresh
    system of the scene; or a callable of no arguments (its result is returned). A system given in
    two jobs is an InputError (its ``data`` would be shared). Every job's settings are checked
    before any job runs (an error names the job). The first job that raises raises here as itself,
    with a note naming the job, after the jobs already running have finished; Ctrl-C cancels the
    jobs not yet started.
    """
    jobs = list(jobs)
    seen = {}
    for i, job in enumerate(jobs):
        system = job.get("system") if isinstance(job, dict) else None
        if system is not None:
            if id(system) in seen:
                raise InputError(f"jobs {seen[id(system)]} and {i} share one system; give each job its own "
                                 "(its Pinocchio Data is written by the run)")
            seen[id(system)] = i
    tasks = _tasks(jobs)
    if threads is None:
        threads = os.cpu_count() or 1
    elif isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise InputError(f"threads must be a positive integer (or None: one per core), got {threads!r}")
    bar = None
    if progress:
        import sys

        from tqdm import tqdm
        bar = tqdm(total=len(tasks), unit="run", file=sys.stderr, leave=False, disable=None)
    pool = thread_pool(threads)
    try:
        futures = [pool.submit(t) for t in tasks]
        out = []
        for i, f in enumerate(futures):
            try:
                out.append(f.result())
            except BaseException as exc:
                exc.add_note(f"raised by run_many's job {i}")
                raise
            if bar is not None:
                bar.update(1)
        return out
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        if bar is not None:
            bar.close()
