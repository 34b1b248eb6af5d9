"""Offline playback: one self-contained HTML file that replays a run in the meshcat viewer.

:func:`playback_html` turns a robot (or a :class:`~pin_nh.dynamics.ConstrainedSystem`, which
adds the contact points' ground trace) and a :class:`~pin_nh.trajectory.Trajectory` into the
bytes of a page that needs no server, no Python and no network: the meshcat viewer's own
JavaScript bundle is inlined, and the scene is a list of meshcat commands (``SetObject``,
``SetTransform``, ``SetProperty``, ``SetAnimation``) packed with msgpack and base64 in the page,
replayed by a short script through ``Viewer.handle_command_bytearray``. No meshcat server is
started to write it.

What the page shows
-------------------
* the robot's visual (or collision) geometry from its URDF: mesh files embedded once each
  (STL as bytes, DAE/OBJ as text; other formats as the triangles Pinocchio loaded), URDF
  primitives as meshcat primitives;
* a ground plane under the whole path and the contact points' ground trace (one line per
  contact, :func:`pin_nh.plots.contact_traces` at the frame times);
* the motion as a meshcat animation of the joints that carry geometry (placements oMi from
  forward kinematics; each geometry object hangs below its joint at its fixed placement, so
  the file grows with the moving joints, not the number of meshes) at ``fps`` frames per
  second: the trajectory is resampled at t0 + k / fps (and its last time), each
  configuration interpolated on the Lie group between the two saved states around it
  (``pin.interpolate``), not frame-skipped; playback is real time (``speed`` = 1) and loops;
* the camera framing the whole path at start, the scene name in the title and an overlay with
  the playback time.

Every name that reaches the page (scene, robot, geometry and file names; a URDF is input) is
escaped for HTML, and geometry names are reduced to ``[A-Za-z0-9_.-]`` in meshcat paths (the
viewer's scene tree shows them as HTML). The output is byte-identical for equal inputs: object
ids are counters, not random UUIDs, and floats are packed in single precision.

Sizes (10 s at 30 fps): rolling_wheel 0.89 MB (0.85 MB of it the viewer bundle); tiago_base
7.3 MB with visual meshes, 1.4 MB with ``geometry="collision"`` (each under its 2 / 20 MB bound).

The page exposes ``window.pin_nh = {duration, t0, fps, frames, scene, seek(t), play(), pause(),
time(), placement(path), project(points), showRobot(flag)}`` so that tests (and users'
scripts) can drive it deterministically.

:class:`HeadlessChromium` opens a written page in headless Chromium through the DevTools
protocol over a pipe (``--remote-debugging-pipe``: no port is opened);
:func:`playback_screenshots` returns PNG screenshots at given playback times, with the page's
JavaScript errors.
"""
from __future__ import annotations

import base64
import html
import json
import math
import os
import re
import select
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from .errors import InputError, ModelError
from .trajectory import _atomic_write

GEOMETRY_KINDS = ("visual", "collision")
MESH_TEXT_FORMATS = {".dae": "dae", ".obj": "obj"}
TRACE_COLORS = (0xD62728, 0x1F77B4, 0x2CA02C, 0x9467BD, 0xFF7F0E, 0x17BECF, 0x8C564B, 0xE377C2)
TRACE_LIFT = 2e-3        # the trace is drawn this far above the ground plane [m]
GROUND_THICKNESS = 0.01  # the ground plane's top face is 1 mm below z = 0 (no z-fighting)
CAMERA_FOV_DEG = 75.0    # meshcat's default perspective camera


def _meshcat():
    import warnings
    with warnings.catch_warnings():  # meshcat's package import pulls in its (unused) zmq server module
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat.animation as ma
        import meshcat.commands as mc
        import meshcat.geometry as mg
        import meshcat.path as mp
    import umsgpack
    return SimpleNamespace(anim=ma, cmd=mc, geom=mg, Path=mp.Path, umsgpack=umsgpack)


def viewer_js_path() -> Path:
    """The meshcat viewer bundle shipped inside the installed ``meshcat`` package."""
    import meshcat
    p = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    if not p.is_file():  # pragma: no cover - part of the meshcat wheel
        raise ModelError(f"the meshcat viewer bundle is missing: {p}")
    return p


def _viewer_js() -> str:
    js = viewer_js_path().read_text(encoding="utf-8")
    if "</script" in js.lower() or "<!--" in js:  # would end or break the inline <script>
        raise ModelError(f"{viewer_js_path()} cannot be inlined in a <script> element (it contains "
                         "'</script' or '<!--'); use meshcat 0.3.2's bundle")
    return js


# --- names and escaping ----------------------------------------------------------------
_SAFE = re.compile(r"[^A-Za-z0-9_.-]")


def safe_path_name(name: str) -> str:
    """``name`` reduced to ``[A-Za-z0-9_.-]`` (others become ``_``) for a meshcat path."""
    s = _SAFE.sub("_", str(name))
    return s or "_"


def script_json(obj) -> str:
    """JSON that is safe inside an HTML ``<script>`` element (no ``<``, ``>`` or ``&``)."""
    s = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return s.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


# --- resampling --------------------------------------------------------------------------
def frame_times(t, fps):
    """Frame times t0 + k / fps up to the last saved time, which is always the last frame."""
    t = np.asarray(t, dtype=float)
    t0, t1 = float(t[0]), float(t[-1])
    n = int(math.floor((t1 - t0) * fps + 1e-9))
    times = t0 + np.arange(n + 1) / fps
    if t1 - times[-1] > 1e-9 / fps:
        times = np.append(times, t1)
    else:
        times[-1] = t1 if n > 0 else t0
    return times


def resample(model, t, q, times):
    """Configurations at ``times``, interpolated on the Lie group between saved states.

    Between saved states i and i + 1, q(τ) = interpolate(q_i, q_{i+1}, α) with
    α = (τ - t_i) / (t_{i+1} - t_i): the constant-velocity geodesic (``pin.interpolate``),
    exact for vector-space joints and right for planar / free-flyer roots.
    """
    t = np.asarray(t, dtype=float)
    out = np.empty((len(times), model.nq))
    if len(t) == 1:
        out[:] = q[0]
        return out
    idx = np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 2)
    for k, (tau, i) in enumerate(zip(times, idx)):
        h = t[i + 1] - t[i]
        a = 1.0 if h <= 0 else min(max((tau - t[i]) / h, 0.0), 1.0)
        out[k] = pin.interpolate(model, q[i], q[i + 1], a)
    return out


# --- geometry ----------------------------------------------------------------------------
class _Ids:
    """Deterministic object ids (meshcat's are random UUIDs): reproducible bytes."""

    def __init__(self):
        self.n = 0

    def __call__(self, element):
        self.n += 1
        element.uuid = f"pin-nh-{self.n:06d}"
        return element


def _mesh_ref_class(mg):
    class MeshRef(mg.Geometry):
        """A mesh file stored once in the page's mesh table, referenced by index."""

        def __init__(self, index, fmt):
            super().__init__()
            self.index, self.fmt = index, fmt

        def lower(self, object_data):
            return {"uuid": self.uuid, "type": "_meshfile_geometry", "format": self.fmt,
                    "data": "", "pin_nh_mesh": self.index}
    return MeshRef


class _Meshes:
    """The page's mesh table: each file's bytes once, whatever number of objects use it."""

    def __init__(self):
        self.index = {}
        self.table = []

    def add(self, key, fmt, data: bytes):
        if key not in self.index:
            self.index[key] = len(self.table)
            self.table.append([fmt, base64.b64encode(data).decode("ascii")])
        return self.index[key]


def _bvh_stl(geom) -> bytes:
    """Binary STL of the triangles of a coal BVH model (mesh formats meshcat cannot read)."""
    nv, nt = geom.num_vertices, geom.num_tris
    if nv == 0 or nt == 0:
        return b""
    V = np.asarray(geom.vertices(), dtype=np.float32)
    T = np.array([[geom.tri_indices(i)[j] for j in range(3)] for i in range(nt)], dtype=np.int64)
    rec = np.zeros(nt, dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = V[T]
    return b"\0" * 80 + np.uint32(nt).tobytes() + rec.tobytes()


def _material(mc, go, ids):
    rgba = np.asarray(go.meshColor, dtype=float)
    if rgba.shape != (4,) or not (np.isfinite(rgba).all() and (rgba >= 0).all() and (rgba <= 1).all()):
        raise ModelError(f"geometry {go.name!r}: colour rgba {rgba.tolist()} must be 4 numbers in [0, 1]")
    r, g, b = (int(round(255 * x)) for x in rgba[:3])
    alpha = float(rgba[3])
    return ids(mc.geom.MeshPhongMaterial(color=(r << 16) | (g << 8) | b, opacity=alpha,
                                         transparent=alpha < 1.0))


def _shape_parts(mc, go, meshes, ids):
    """[(meshcat geometry, 4x4 transform of the part in the geometry frame)] for one object."""
    import coal
    mg = mc.geom
    shape = go.geometry
    eye = np.eye(4)
    y_to_z = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)
    if isinstance(shape, coal.Box):
        return [(mg.Box(list(2 * np.asarray(shape.halfSide))), eye)]
    if isinstance(shape, coal.Sphere):
        return [(mg.Sphere(float(shape.radius)), eye)]
    if isinstance(shape, coal.Ellipsoid):
        return [(mg.Ellipsoid(list(np.asarray(shape.radii))), eye)]
    if isinstance(shape, coal.Cylinder):  # meshcat cylinders lie along y, coal's along z
        return [(mg.Cylinder(2 * shape.halfLength, float(shape.radius)), y_to_z)]
    if isinstance(shape, coal.Cone):
        return [(mg.Cylinder(2 * shape.halfLength, radiusTop=0.0, radiusBottom=float(shape.radius)), y_to_z)]
    if isinstance(shape, coal.Capsule):
        parts = [(mg.Cylinder(2 * shape.halfLength, float(shape.radius)), y_to_z)]
        for s in (-1.0, 1.0):
            m = np.eye(4)
            m[2, 3] = s * shape.halfLength
            parts.append((mg.Sphere(float(shape.radius)), m))
        return parts
    if isinstance(shape, (coal.BVHModelBase, coal.ConvexBase)):
        scale = np.diag(list(np.asarray(go.meshScale, dtype=float)) + [1.0])
        path = Path(go.meshPath) if go.meshPath else None
        ext = path.suffix.lower() if path is not None else ""
        MeshRef = _mesh_ref_class(mg)
        if path is not None and path.is_file() and ext in (".stl", *MESH_TEXT_FORMATS):
            fmt = "stl" if ext == ".stl" else MESH_TEXT_FORMATS[ext]
            return [(MeshRef(meshes.add(str(path), fmt, path.read_bytes()), fmt), scale)]
        if isinstance(shape, coal.BVHModelBase):  # the triangles Pinocchio already holds, scaled
            data = _bvh_stl(shape)
            if data:
                return [(MeshRef(meshes.add(f"bvh:{go.name}", "stl", data), "stl"), eye)]
    raise ModelError(f"geometry {go.name!r}: cannot show a {type(shape).__name__}; shown are Box, "
                     "Sphere, Ellipsoid, Cylinder, Cone, Capsule and meshes (STL/DAE/OBJ files, or "
                     "any mesh Pinocchio loaded)")


def _bounding_radius(go) -> float:
    shape = go.geometry
    try:
        shape.computeLocalAABB()
        r = float(shape.aabb_radius) + float(np.linalg.norm(shape.aabb_center))
    except (AttributeError, RuntimeError):
        r = 0.0
    if not math.isfinite(r):
        r = 0.0
    return r  # meshes: Pinocchio's vertices already carry the URDF scale


# --- the page ----------------------------------------------------------------------------
@dataclass
class PlaybackReport:
    """What :func:`write_playback` wrote: file, size, frames, duration, time it took."""

    path: Path
    size_bytes: int
    write_time_s: float
    frames: int
    duration_s: float
    meshes: int
    geometry: str
    animated_joints: int

    def line(self) -> str:
        return (f"wrote {self.path} ({self.size_bytes / 1e6:.2f} MB, {self.frames} frames, "
                f"{self.duration_s:g} s of motion, {self.animated_joints} moving joints, {self.meshes} mesh "
                f"files, {self.geometry} geometry, "
                f"{self.write_time_s:.2f} s)")


def check_options(fps=30, geometry="visual", speed=1.0):
    """Raise :class:`InputError` unless the playback options are valid (before a long run)."""
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
        raise InputError(f"fps must be a positive number of frames per second, got {fps!r}")
    if geometry not in GEOMETRY_KINDS:
        raise InputError(f"geometry must be one of {', '.join(GEOMETRY_KINDS)}, got {geometry!r}")
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not math.isfinite(speed) or speed <= 0:
        raise InputError(f"speed must be a positive playback-speed factor (1 = real time), got {speed!r}")


def _check_inputs(model, traj, fps, geometry, speed):
    check_options(fps, geometry, speed)
    q = np.asarray(traj.q, dtype=float)
    t = np.asarray(traj.t, dtype=float)
    if q.ndim != 2 or q.shape[1] != model.nq:
        raise InputError(f"trajectory configurations have shape {q.shape}, but the model has nq = {model.nq} "
                         f"(need N x {model.nq}: is it the same robot?)")
    if len(t) != len(q) or len(t) == 0:
        raise InputError(f"trajectory has {len(t)} times for {len(q)} configurations (need the same, at least 1)")
    if not (np.isfinite(t).all() and np.isfinite(q).all()):
        raise InputError("trajectory has non-finite times or configurations; only finite states can be shown")
    if np.any(np.diff(t) < 0):
        raise InputError("trajectory times must be non-decreasing")
    return t, q


def playback_html(robot_or_system, traj, fps=30, geometry="visual", title=None, speed=1.0,
                  traces=True) -> tuple[bytes, dict]:
    """The playback page for ``traj`` as bytes, and facts about it (frames, duration, meshes).

    Parameters
    ----------
    robot_or_system : a :class:`pin_nh.model.Robot`, or a ``ConstrainedSystem`` (its robot,
        plus the ground trace of its contacts).
    traj : a :class:`pin_nh.trajectory.Trajectory` (or anything with ``t`` and ``q``).
    fps : frames per second of the animation (the trajectory is resampled, see :func:`resample`).
    geometry : ``"visual"`` (default) or ``"collision"`` (usually far smaller meshes).
    title : scene name shown in the title and overlay (default: the run's ``scene``, else the
        robot's name).
    speed : playback speed factor, 1 = real time.
    traces : draw the contact points' ground trace (needs a system with contacts).
    """
    system = robot_or_system if hasattr(robot_or_system, "constraints") else None
    robot = robot_or_system.robot if system is not None else robot_or_system
    model = robot.model
    t, q = _check_inputs(model, traj, fps, geometry, speed)
    fps, speed = float(fps), float(speed)  # 30 and 30.0 must give the same bytes
    mc = _meshcat()
    mg, Path_ = mc.geom, mc.Path
    summary = getattr(traj, "summary", {}) or {}
    scene = str(title if title is not None else summary.get("scene") or robot.name)

    times = frame_times(t, fps)
    Q = resample(model, t, q, times)
    gmodel = robot.geometry_model(geometry)
    gdata = gmodel.createData()
    data = model.createData()

    ids = _Ids()
    meshes = _Meshes()
    commands = []
    # one node per joint that carries geometry, animated with the joint's placement oMi; the
    # geometry objects sit below it at their fixed placement in the joint frame
    joint_nodes = {}
    for go in gmodel.geometryObjects:
        j = int(go.parentJoint)
        if j not in joint_nodes:
            joint_nodes[j] = f"j{j:03d}_{safe_path_name(model.names[j])}"
    for i, go in enumerate(gmodel.geometryObjects):
        base = ("pin_nh", "robot", joint_nodes[int(go.parentJoint)], f"g{i:03d}_{safe_path_name(go.name)}")
        commands.append(mc.cmd.SetTransform(go.placement.homogeneous, Path_(base)).lower())
        for k, (shape, mat) in enumerate(_shape_parts(mc, go, meshes, ids)):
            path = Path_(base + (f"part{k}",))
            obj = ids(mg.Mesh(ids(shape), _material(mc, go, ids)))
            commands.append(mc.cmd.SetObject(obj, path=path).lower())
            commands.append(mc.cmd.SetTransform(mat, path).lower())

    # joint placements at every frame (forward kinematics), geometry origins for the framing
    moving = sorted(j for j in joint_nodes if j > 0)
    pos = np.empty((len(times), len(moving), 3))
    quat = np.empty((len(times), len(moving), 4))
    origins = np.empty((len(times), gmodel.ngeoms, 3))
    for k in range(len(times)):
        pin.forwardKinematics(model, data, Q[k])
        pin.updateGeometryPlacements(model, data, gmodel, gdata)
        for n, j in enumerate(moving):
            M = data.oMi[j]
            pos[k, n] = M.translation
            quat[k, n] = pin.Quaternion(M.rotation).coeffs()  # x, y, z, w: three.js order
        for g in range(gmodel.ngeoms):
            origins[k, g] = gdata.oMg[g].translation
    # keep quaternion signs continuous so that interpolation between keys is the short way
    for k in range(1, len(times)):
        flip = np.einsum("ni,ni->n", quat[k], quat[k - 1]) < 0
        quat[k, flip] *= -1

    clips = {}
    keys = [float(np.float32(x)) for x in (times - times[0]) * fps]
    for n, j in enumerate(moving):
        tracks = {
            "position": mc.anim.AnimationTrack("position", "vector3", list(keys), pos[:, n].tolist()),
            "quaternion": mc.anim.AnimationTrack("quaternion", "quaternion", list(keys), quat[:, n].tolist()),
        }
        clips[Path_(("pin_nh", "robot", joint_nodes[j]))] = mc.anim.AnimationClip(tracks=tracks, fps=fps)

    # ground trace of the contacts and the ground plane under the whole path
    pts = [origins.reshape(-1, 3)]
    trace_info = []
    if traces and system is not None and system.constraints:
        tr = _contact_traces(system, Q)
        for c, (cname, P) in enumerate(tr.items()):
            P = np.array(P, dtype=float)
            P[:, 2] += TRACE_LIFT
            line = ids(mg.Line(ids(mg.PointsGeometry(P.T.astype(np.float32))),
                               ids(mg.LineBasicMaterial(color=TRACE_COLORS[c % len(TRACE_COLORS)]))))
            commands.append(mc.cmd.SetObject(line, path=Path_(("pin_nh", "traces", f"{c:02d}_{safe_path_name(cname)}"))).lower())
            pts.append(P)
            trace_info.append(cname)
    pts = np.concatenate(pts)
    extent = max([_bounding_radius(go) for go in gmodel.geometryObjects] + [0.1])
    lo, hi = pts.min(axis=0) - extent, pts.max(axis=0) + extent
    lo[2] = min(lo[2], 0.0)
    center = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 0.2)
    size = hi[:2] - lo[:2] + extent
    ground = ids(mg.Mesh(ids(mg.Box([float(size[0]), float(size[1]), GROUND_THICKNESS])),
                         ids(mg.MeshLambertMaterial(color=0xDDDDDD))))
    gpath = Path_(("pin_nh", "ground"))
    commands.append(mc.cmd.SetObject(ground, path=gpath).lower())
    M = np.eye(4)
    M[:3, 3] = [center[0], center[1], -0.5 * GROUND_THICKNESS - 1e-3]
    commands.append(mc.cmd.SetTransform(M, gpath).lower())

    # camera: orbit centre at the middle of the path, looking from the south-west and above.
    # meshcat's camera frame is three.js's y-up world (its "rotated" node undoes the scene's
    # z-up rotation): a z-up point (x, y, z) is (x, z, -y) there; the orbit target is set by
    # the page script (OrbitControls aims at a world point, not at the camera node's origin).
    dist = 1.05 * radius / math.tan(math.radians(CAMERA_FOV_DEG / 2))
    d = np.array([-0.45, -0.55, 0.75])
    target = np.array([center[0], center[1], max(center[2], 0.0)])
    eye = target + d * dist / np.linalg.norm(d)
    cam = Path_(("Cameras", "default", "rotated", "<object>"))
    commands.append(mc.cmd.SetProperty("position", [float(eye[0]), float(eye[2]), float(-eye[1])], cam).lower())
    commands.append(mc.cmd.SetProperty("far", float(max(100.0, 10 * (dist + radius))), cam).lower())

    anim = mc.anim.Animation(clips=clips, default_framerate=fps)
    commands.append(mc.cmd.SetAnimation(anim, play=True, repetitions=float("inf")).lower())

    duration = float(times[-1] - times[0])
    blobs = [base64.b64encode(mc.umsgpack.packb(c, force_float_precision="single")).decode("ascii")
             for c in commands]
    config = {"scene": scene, "robot": robot.name, "t0": float(times[0]), "duration": duration,
              "fps": float(fps), "frames": int(len(times)), "speed": float(speed),
              "status": str(getattr(traj, "status", "ok")), "traces": trace_info,
              "target": [float(target[0]), float(target[2]), float(-target[1])]}
    page = _PAGE.format(
        title=html.escape(f"{scene} · pin_nh playback"),
        scene=html.escape(scene),
        robot=html.escape(robot.name),
        viewer_js=_viewer_js(),
        config=script_json(config),
        meshes=script_json(meshes.table),
        commands=script_json(blobs),
        boot=_BOOT_JS,
    )
    info = dict(frames=int(len(times)), duration_s=duration, meshes=len(meshes.table), geometry=geometry,
                animated_joints=len(moving))
    return page.encode("utf-8"), info


def _contact_traces(system, Q):
    from .plots import contact_traces
    return contact_traces(system, SimpleNamespace(q=Q))


def write_playback(path, robot_or_system, traj, **kw) -> PlaybackReport:
    """Write the playback page of ``traj`` to ``path`` (atomically); see :func:`playback_html`."""
    t0 = time.perf_counter()
    page, info = playback_html(robot_or_system, traj, **kw)
    path = Path(path)
    _atomic_write(path, page)
    return PlaybackReport(path=path, size_bytes=len(page), write_time_s=time.perf_counter() - t0, **info)


# --- headless Chromium over the DevTools protocol (tests, README screenshots) ----------------
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable: ``$PIN_NH_CHROMIUM``, else the first on ``PATH``."""
    env = os.environ.get("PIN_NH_CHROMIUM")
    if env:
        return env if os.path.isfile(env) and os.access(env, os.X_OK) else None
    for name in CHROMIUM_NAMES:
        p = shutil.which(name)
        if p:
            return p
    return None


class BrowserError(RuntimeError):
    """Headless Chromium failed to start, answer or load a page."""


class HeadlessChromium:
    """A headless Chromium driven through the DevTools protocol over a pipe.

    ``--remote-debugging-pipe`` makes the browser read commands on its fd 3 and answer on
    fd 4 (NUL-separated JSON), so no port is opened; the browser is offline (background
    networking, component updates, sync off) with a throw-away profile, and WebGL runs on
    SwiftShader. Use as a context manager; :meth:`close` ends the browser process it started.
    JavaScript exceptions, ``console.error`` calls, error log entries and dialogs (``alert``)
    of the page are collected in :attr:`errors` and :attr:`dialogs`, the URLs it requested in
    :attr:`requests`.
    """

    def __init__(self, executable=None, width=1024, height=640, timeout=60.0):
        exe = executable or find_chromium()
        if not exe:
            raise BrowserError("no Chromium found (looked for $PIN_NH_CHROMIUM, "
                               f"{', '.join(CHROMIUM_NAMES)}); on Debian: apt-get install -y chromium")
        self.timeout = float(timeout)
        self.errors, self.dialogs, self.requests = [], [], []
        self._events, self._buf, self._id = [], b"", 0
        self._profile = tempfile.mkdtemp(prefix="pin-nh-chromium-")
        cmd_r, cmd_w = os.pipe()   # we write commands, the browser reads them on fd 3
        res_r, res_w = os.pipe()   # the browser writes answers on fd 4
        hi_r = os.dup(cmd_r) if cmd_r < 5 else cmd_r
        hi_w = os.dup(res_w) if res_w < 5 else res_w
        while hi_r < 5:
            hi_r = os.dup(hi_r)
        while hi_w < 5:
            hi_w = os.dup(hi_w)

        def child_fds():
            os.dup2(hi_r, 3)
            os.dup2(hi_w, 4)

        args = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--disable-extensions",
                "--disable-default-apps", "--no-first-run", "--no-default-browser-check",
                "--mute-audio", "--hide-scrollbars", "--allow-file-access-from-files",
                f"--window-size={int(width)},{int(height)}", f"--user-data-dir={self._profile}",
                "--remote-debugging-pipe", "about:blank"]
        try:
            self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                         stderr=subprocess.DEVNULL, pass_fds=(3, 4), preexec_fn=child_fds)
        except OSError as exc:
            shutil.rmtree(self._profile, ignore_errors=True)
            raise BrowserError(f"cannot start {exe}: {exc}") from exc
        finally:
            for fd in {cmd_r, res_w, hi_r, hi_w}:
                os.close(fd)
        self._w, self._r = cmd_w, res_r
        self.width, self.height = int(width), int(height)
        try:
            target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
            self.session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
            for method in ("Runtime.enable", "Page.enable", "Log.enable", "Network.enable"):
                self.send(method, session=True)
            self.send("Emulation.setDeviceMetricsOverride", {"width": self.width, "height": self.height,
                                                              "deviceScaleFactor": 1, "mobile": False}, session=True)
        except BaseException:
            self.close()
            raise

    # protocol
    def _read_message(self, deadline):
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError(f"Chromium did not answer within {self.timeout:g} s")
            ready, _, _ = select.select([self._r], [], [], left)
            if ready:
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise BrowserError("Chromium closed the DevTools pipe (crashed or exited)")
                self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def _on_event(self, msg):
        method, params = msg.get("method"), msg.get("params", {})
        if method == "Runtime.exceptionThrown":
            d = params.get("exceptionDetails", {})
            text = d.get("exception", {}).get("description") or d.get("text", "")
            self.errors.append(f"exception: {text}")
        elif method == "Runtime.consoleAPICalled" and params.get("type") == "error":
            args = [a.get("value", a.get("description", "")) for a in params.get("args", [])]
            self.errors.append("console.error: " + " ".join(str(a) for a in args))
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            self.errors.append("log: " + params["entry"].get("text", ""))
        elif method == "Network.requestWillBeSent":
            self.requests.append(params.get("request", {}).get("url", ""))
        elif method == "Page.javascriptDialogOpening":
            self.dialogs.append(params.get("message", ""))
            self.send("Page.handleJavaScriptDialog", {"accept": True}, session=True, wait=False)
        self._events.append(method)

    def send(self, method, params=None, session=False, wait=True):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = self.session
        data = json.dumps(msg).encode() + b"\0"
        while data:
            data = data[os.write(self._w, data):]
        if not wait:
            return None
        my_id, deadline = self._id, time.monotonic() + self.timeout
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == my_id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error'].get('message')}")
                return reply.get("result", {})
            if "method" in reply:
                self._on_event(reply)

    def wait_event(self, method):
        deadline = time.monotonic() + self.timeout
        if method in self._events:
            self._events.remove(method)
            return
        while True:
            msg = self._read_message(deadline)
            if "method" in msg:
                self._on_event(msg)
                if msg["method"] == method:
                    self._events.remove(method)
                    return

    # page
    def open(self, path):
        """Load a local file and wait for its ``load`` event."""
        self._events.clear()
        self.send("Page.navigate", {"url": Path(path).resolve().as_uri()}, session=True)
        self.wait_event("Page.loadEventFired")

    def evaluate(self, expression, await_promise=False):
        """The value of a JavaScript expression in the page (JSON-serialisable values)."""
        r = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                           "awaitPromise": await_promise}, session=True)
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise BrowserError(f"{expression!r} threw: {d.get('exception', {}).get('description') or d.get('text')}")
        return r.get("result", {}).get("value")

    def next_frames(self, n=2):
        """Wait until the page has drawn ``n`` more animation frames."""
        self.evaluate("new Promise(function (r) { var k = %d; (function f() { if (k-- <= 0) r(true); "
                      "else requestAnimationFrame(f); })(); })" % int(n), await_promise=True)

    def screenshot(self) -> bytes:
        """PNG of the page as it is drawn now."""
        return base64.b64decode(self.send("Page.captureScreenshot", {"format": "png"}, session=True)["data"])

    def close(self):
        """Close the browser it started (politely, then by its process id) and its profile."""
        if getattr(self, "proc", None) is None:
            return
        try:
            self.send("Browser.close", wait=False)
        except (OSError, BrowserError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
        for fd in (self._w, self._r):
            try:
                os.close(fd)
            except OSError:
                pass
        self.proc = None
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def playback_screenshots(html_path, times, **browser) -> tuple[list[bytes], dict, list[str]]:
    """PNG screenshots of a playback page at playback ``times`` [s from the start].

    Returns (screenshots, the page's ``pin_nh`` facts, JavaScript errors seen).
    """
    with HeadlessChromium(**browser) as b:
        b.open(html_path)
        b.next_frames(3)
        facts = b.evaluate("window.pin_nh ? {duration: pin_nh.duration, frames: pin_nh.frames, "
                           "fps: pin_nh.fps, scene: pin_nh.scene, t0: pin_nh.t0} : null")
        if facts is None:
            raise BrowserError(f"{html_path} has no window.pin_nh: not a pin_nh playback page, or it failed: {b.errors}")
        shots = []
        for t in times:
            b.evaluate(f"pin_nh.seek({float(t)!r})")
            b.next_frames(2)
            shots.append(b.screenshot())
        return shots, facts, list(b.errors)


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="generator" content="pin_nh">
<title>{title}</title>
<style>
body {{ margin: 0; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#pin-nh-overlay {{ position: fixed; left: 10px; top: 10px; padding: 6px 10px; border-radius: 4px;
  background: rgba(255, 255, 255, 0.8); color: #222; font-size: 14px; pointer-events: none; }}
#pin-nh-time {{ font-variant-numeric: tabular-nums; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="pin-nh-overlay"><b id="pin-nh-scene">{scene}</b> <span id="pin-nh-robot">({robot})</span><br><span id="pin-nh-time"></span></div>
<script>{viewer_js}</script>
<script type="application/json" id="pin-nh-config">{config}</script>
<script type="application/json" id="pin-nh-meshes">{meshes}</script>
<script type="application/json" id="pin-nh-commands">{commands}</script>
<script>{boot}</script>
</body>
</html>
"""

_BOOT_JS = r"""
(function () {
  "use strict";
  function json(id) { return JSON.parse(document.getElementById(id).textContent); }
  function bytes(b64) {
    var s = atob(b64), a = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    return a;
  }
  var cfg = json("pin-nh-config"), meshes = json("pin-nh-meshes"), commands = json("pin-nh-commands");
  var decoded = {};
  function mesh(i) {
    if (!(i in decoded)) {
      var m = meshes[i], b = bytes(m[1]);
      decoded[i] = (m[0] === "stl") ? b : new TextDecoder().decode(b);
    }
    return decoded[i];
  }
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  var handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {
    if (cmd.type === "set_object" && cmd.object && cmd.object.geometries) {
      cmd.object.geometries.forEach(function (g) {
        if (g.pin_nh_mesh !== undefined) { g.data = mesh(g.pin_nh_mesh); delete g.pin_nh_mesh; }
      });
    }
    handle(cmd);
  };
  commands.forEach(function (c) { viewer.handle_command_bytearray(bytes(c)); });
  viewer.controls.target.set(cfg.target[0], cfg.target[1], cfg.target[2]);
  viewer.controls.update();
  var anim = viewer.animator;
  anim.mixer.timeScale = cfg.speed;
  var label = document.getElementById("pin-nh-time");
  function show() {
    label.textContent = "t = " + (cfg.t0 + anim.time).toFixed(2) + " s / " +
      (cfg.t0 + cfg.duration).toFixed(2) + " s" + (cfg.status !== "ok" ? " (run " + cfg.status + ")" : "");
  }
  function tick() { show(); requestAnimationFrame(tick); }
  tick();
  window.pin_nh = {
    viewer: viewer, duration: anim.duration, t0: cfg.t0, fps: cfg.fps, frames: cfg.frames,
    scene: cfg.scene, robot: cfg.robot, traces: cfg.traces,
    seek: function (t) { anim.pause(); anim.seek(t); anim.display_progress(t); show(); viewer.render(); return anim.time; },
    play: function () { anim.play(); },
    pause: function () { anim.pause(); },
    time: function () { return anim.time; },
    placement: function (path) {  // 4x4 (column-major) of a scene node in the z-up world frame
      viewer.scene.updateMatrixWorld(true);
      var o = viewer.scene_tree.find(path).object;
      var m = new MeshCat.THREE.Matrix4().copy(viewer.scene.matrixWorld).invert().multiply(o.matrixWorld);
      return Array.prototype.slice.call(m.elements);
    },
    project: function (points) {  // z-up world points -> normalized device coordinates now
      viewer.scene.updateMatrixWorld(true);
      viewer.camera.updateMatrixWorld(true);
      return points.map(function (p) {
        var v = new MeshCat.THREE.Vector3(p[0], p[1], p[2]).applyMatrix4(viewer.scene.matrixWorld);
        v.project(viewer.camera);
        return [v.x, v.y, v.z];
      });
    },
    showRobot: function (flag) {
      viewer.scene_tree.find(["pin_nh", "robot"]).object.visible = !!flag;
      viewer.render();
    }
  };
})();
"""
