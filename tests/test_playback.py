"""Offline HTML playback: resampling, reproducible bytes, escaping, sizes, and a real browser.

The browser tests open the written page in headless Chromium (Debian's ``chromium``), driven
by Playwright (tests/browser.py). Without Chromium they skip, except when ``CI`` is set (as CI
services do), where a missing browser is a failure.
"""
import io
import math
import os
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

import pin_nh
from pin_nh import cli
from pin_nh.errors import InputError
from pin_nh.plots import contact_traces
from browser import HeadlessChromium, find_chromium, profile_processes
from conftest import missing
from pin_nh.playback import (frame_times, playback_html, resample, safe_path_name, viewer_js_path,
                             write_playback)

EVIL = "<script>alert(1)</script>"
EVIL_FILE = "<img src=x onerror=alert(1)>.stl"


@pytest.fixture(scope="module")
def wheel_run():
    scene = pin_nh.get_scene("rolling_wheel")
    return scene, scene.system(), scene.run(T=10.0)


# --- resampling ----------------------------------------------------------------------------
def test_frame_times_cover_the_run_at_fps():
    t = np.linspace(0.0, 10.0, 1001)
    ft = frame_times(t, 30)
    assert len(ft) == 301 and ft[0] == 0.0 and ft[-1] == 10.0
    assert np.allclose(np.diff(ft), 1 / 30)
    ft = frame_times(np.array([0.5, 1.0, 1.27]), 10)  # the last saved time is always a frame
    assert np.allclose(ft, [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.27])
    assert frame_times(np.array([2.0]), 30).tolist() == [2.0]  # a single state: one still frame


def test_resampling_is_lie_group_interpolation_not_frame_skipping():
    """A planar base on a circle (constant body twist), saved every 0.5 s, resampled at 30 fps.

    The constant-twist motion is exp(t ξ) on SE(2), so interpolation on the group is exact:
    every frame must lie on the closed-form circle x = R sin ωt, y = R (1 - cos ωt), heading ωt,
    including frames between saved states (frame skipping or interpolating cos/sin linearly
    would leave it).
    """
    model = pin.Model()
    model.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "root_joint")
    v, w = 1.0, 0.8
    R = v / w
    ts = np.arange(0.0, 5.0 + 1e-9, 0.5)
    q = np.array([[R * math.sin(w * t), R * (1 - math.cos(w * t)), math.cos(w * t), math.sin(w * t)] for t in ts])
    ft = frame_times(ts, 30)
    Q = resample(model, ts, q, ft)
    exact = np.array([[R * math.sin(w * t), R * (1 - math.cos(w * t)), math.cos(w * t), math.sin(w * t)] for t in ft])
    assert np.abs(Q - exact).max() < 1e-12
    mid = np.argmin(np.abs(ft - 0.25))
    assert np.linalg.norm(Q[mid] - q[0]) > 0.1 and np.linalg.norm(Q[mid] - q[1]) > 0.1


# --- the page ----------------------------------------------------------------------------
def test_same_run_gives_byte_identical_html(wheel_run, tmp_path):
    scene, system, traj = wheel_run
    a = write_playback(tmp_path / "a.html", system, traj, title=scene.name)
    scene2 = pin_nh.get_scene("rolling_wheel")  # a fresh model: nothing cached in common
    b = write_playback(tmp_path / "b.html", scene2.system(), pin_nh.Trajectory.load(_saved(traj, tmp_path)),
                       title=scene2.name)
    assert (tmp_path / "a.html").read_bytes() == (tmp_path / "b.html").read_bytes()
    assert a.size_bytes == b.size_bytes == os.path.getsize(tmp_path / "a.html")
    same, _ = playback_html(system, traj, fps=30.0, title=scene.name)  # as the CLI passes it
    assert same == (tmp_path / "a.html").read_bytes()
    other, _ = playback_html(system, traj, fps=25, title=scene.name)
    assert other != (tmp_path / "a.html").read_bytes()


def _saved(traj, tmp_path):
    out = tmp_path / "run"
    traj.save(out)
    return out


def test_rolling_wheel_page_is_self_contained_and_small(wheel_run, tmp_path):
    scene, system, traj = wheel_run
    rep = write_playback(tmp_path / "w.html", system, traj, title=scene.name)
    page = (tmp_path / "w.html").read_text(encoding="utf-8")
    assert rep.frames == 301 and rep.duration_s == pytest.approx(10.0)
    assert rep.size_bytes < 2_000_000, rep.line()
    assert viewer_js_path().read_text(encoding="utf-8") in page   # the viewer is inlined
    assert page.count("<script") == 5 and "<script src" not in page   # nothing is loaded from elsewhere
    assert f"<title>{scene.name} · pin_nh playback</title>" in page


def test_collision_meshes_are_embedded_once_each(tmp_path):
    robot = pin_nh.Robot("example-robot-data:tiago_description/robots/tiago.urdf", "planar")
    g = robot.geometry_model("collision")
    files = {go.meshPath for go in g.geometryObjects if go.meshPath and Path(go.meshPath).is_file()
             and Path(go.meshPath).suffix.lower() in (".stl", ".dae", ".obj")}
    uses = sum(1 for go in g.geometryObjects if go.meshPath in files)
    assert uses > len(files)  # TIAGo reuses meshes (left/right parts): the table must not repeat them
    traj = SimpleNamespace(t=np.array([0.0, 1.0]), q=np.tile(pin.neutral(robot.model), (2, 1)))
    page, info = playback_html(robot, traj, geometry="collision", fps=10)
    assert info["meshes"] == len(files)
    assert page.count(b"pin_nh_mesh") >= 1


@pytest.mark.parametrize("kw, word", [
    (dict(fps=0), "fps"), (dict(fps=-5), "fps"), (dict(fps=float("nan")), "fps"), (dict(fps="30"), "fps"),
    (dict(fps=True), "fps"), (dict(geometry="mesh"), "visual, collision"), (dict(speed=0), "speed"),
])
def test_bad_options_are_named(wheel_run, kw, word):
    _, system, traj = wheel_run
    with pytest.raises(InputError, match=word):
        playback_html(system, traj, **kw)


def test_trajectory_that_does_not_fit_the_model_is_refused(wheel_run):
    _, system, traj = wheel_run
    with pytest.raises(InputError, match="nq = 4"):
        playback_html(system, SimpleNamespace(t=traj.t, q=traj.q[:, :3]))
    q = traj.q.copy()
    q[5, 0] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        playback_html(system, SimpleNamespace(t=traj.t, q=q))


def test_cli_writes_the_page_and_refuses_bad_fps_before_running(tmp_path, capsys):
    out = tmp_path / "run"
    rc = cli.main(["run", "rolling_wheel", "--T", "1", "--out", str(out), "--quiet", "--html",
                   str(tmp_path / "p.html"), "--fps", "12"])
    assert rc == 0 and (out / "trajectory.npz").is_file()
    assert b"pin-nh-commands" in (tmp_path / "p.html").read_bytes()
    rc = cli.main(["run", "rolling_wheel", "--T", "1", "--out", str(tmp_path / "bad"), "--quiet",
                   "--html", str(tmp_path / "q.html"), "--fps", "0"])
    err = capsys.readouterr().err
    assert rc == 2 and "fps must be a positive number" in err
    assert not (tmp_path / "bad").exists() and not (tmp_path / "q.html").exists()


# --- hostile names ---------------------------------------------------------------------------
def _binary_stl(path):
    tri = np.zeros(1, dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    tri["v"] = [[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0]]
    path.write_bytes(b"\0" * 80 + np.uint32(1).tobytes() + tri.tobytes())


def _evil_robot(tmp_path):
    from xml.sax.saxutils import quoteattr
    _binary_stl(tmp_path / EVIL_FILE)
    (tmp_path / (EVIL.replace("/", "_") + ".obj")).write_text("v 0 0 0.2\nv 0.2 0 0.2\nv 0 0.2 0.2\nf 1 2 3\n")
    (tmp_path / "tri.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                      "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                                      "end_header\n0 0 0.3\n0.2 0 0.3\n0 0.2 0.3\n3 0 1 2\n")
    urdf = f"""<?xml version="1.0"?>
<robot name={quoteattr(EVIL)}>
  <link name={quoteattr(EVIL + "_base")}>
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><geometry><box size="0.3 0.2 0.1"/></geometry></visual>
    <visual><geometry><mesh filename={quoteattr(EVIL.replace("/", "_") + ".obj")}/></geometry></visual>
    <visual><geometry><mesh filename="tri.ply"/></geometry></visual>
  </link>
  <link name={quoteattr(EVIL + "_arm")}>
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><geometry><mesh filename={quoteattr(EVIL_FILE)}/></geometry></visual>
  </link>
  <joint name={quoteattr(EVIL + "_joint")} type="continuous">
    <parent link={quoteattr(EVIL + "_base")}/><child link={quoteattr(EVIL + "_arm")}/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
  </joint>
</robot>"""
    (tmp_path / "evil.urdf").write_text(urdf)
    return pin_nh.Robot(tmp_path / "evil.urdf", "planar")


def test_names_from_the_urdf_are_escaped(tmp_path):
    robot = _evil_robot(tmp_path)
    assert robot.name == EVIL
    traj = SimpleNamespace(t=np.array([0.0, 1.0]), q=np.array([[0, 0, 1, 0, 1, 0], [1, 0, 0, 1.0, 0, 1]]))
    page, info = playback_html(robot, traj, title=EVIL + " scene")
    text = page.decode("utf-8")
    assert info["meshes"] == 3  # the STL, the OBJ, and the PLY as the triangles Pinocchio loaded
    for raw in (EVIL, "<img", "</script>alert", "onerror=alert(1)>"):
        assert raw not in text.replace("</script>\n<script", ""), raw
    assert "&lt;script&gt;alert(1)&lt;/script&gt; scene · pin_nh playback</title>" in text


# --- in a real browser -------------------------------------------------------------------------
def _chromium_or_skip():
    exe = find_chromium()
    if exe is None:
        missing("headless Chromium is needed for the browser tests and was not found "
                "(apt-get install -y chromium, or set PIN_NH_CHROMIUM)")
    return exe


def _pixels(png):
    import matplotlib.image as mpimg
    return mpimg.imread(io.BytesIO(png), format="png")[..., :3]


def _changed(a, b, tol=0.02):
    """How many pixels differ by more than ``tol`` in any channel."""
    return int((np.abs(_pixels(a) - _pixels(b)) > tol).any(axis=-1).sum())


@pytest.fixture(scope="module")
def browser():
    exe = _chromium_or_skip()
    with HeadlessChromium(exe, width=800, height=500) as b:
        yield b


def test_page_in_headless_chromium(browser, wheel_run, tmp_path):
    scene, system, traj = wheel_run
    path = tmp_path / "wheel.html"
    write_playback(path, system, traj, title=scene.name)
    browser.errors.clear()
    browser.requests.clear()
    browser.open(path)
    browser.next_frames(3)
    assert browser.errors == [], browser.errors
    assert all(u.startswith(("file:", "data:", "blob:", "about:")) for u in browser.requests), browser.requests
    facts = browser.evaluate(
        "({duration: pin_nh.duration, frames: pin_nh.frames, title: document.title,"
        " actions: pin_nh.viewer.animator.actions.length,"
        " clip: pin_nh.viewer.animator.actions.map(a => a.getClip().duration),"
        " scale: pin_nh.viewer.animator.mixer.timeScale,"
        " overlay: document.getElementById('pin-nh-scene').textContent})")
    moving = {go.parentJoint for go in system.robot.geometry_model("visual").geometryObjects} - {0}
    assert facts["duration"] == pytest.approx(10.0, abs=1e-5)          # the whole run ...
    assert facts["frames"] == 301 and facts["scale"] == 1               # ... at 30 fps, real time
    assert facts["actions"] == len(moving) and all(abs(d - 10.0) < 1e-5 for d in facts["clip"])
    assert facts["title"].startswith(scene.name) and facts["overlay"] == scene.name

    browser.evaluate("pin_nh.seek(0)")
    browser.next_frames(2)
    start = browser.screenshot()
    # the camera frames the whole path at start: every contact point of the run is on screen
    trace = np.concatenate(list(contact_traces(system, traj).values()))[::10]
    ndc = np.array(browser.evaluate(f"pin_nh.project({trace.tolist()!r})"))
    assert np.abs(ndc[:, :2]).max() < 0.95 and (np.abs(ndc[:, 2]) < 1).all()
    assert browser.evaluate("document.getElementById('pin-nh-time').textContent").startswith("t = 0.00 s")
    browser.evaluate("pin_nh.showRobot(false)")
    browser.next_frames(2)
    no_robot = browser.screenshot()
    browser.evaluate("pin_nh.showRobot(true)")
    browser.evaluate("pin_nh.seek(pin_nh.duration)")
    browser.next_frames(2)
    end = browser.screenshot()
    assert browser.evaluate("document.getElementById('pin-nh-time').textContent").startswith("t = 10.00 s")
    # what the browser draws is where Pinocchio puts each geometry at that time
    g = system.robot.geometry_model("visual")
    gdata, data = g.createData(), system.model.createData()
    for t in (0.0, 5.0, 10.0):
        browser.evaluate(f"pin_nh.seek({t})")
        pin.forwardKinematics(system.model, data, resample(system.model, traj.t, traj.q, np.array([t]))[0])
        pin.updateGeometryPlacements(system.model, data, g, gdata)
        for i, go in enumerate(g.geometryObjects):
            node = ["pin_nh", "robot", f"j{go.parentJoint:03d}_{safe_path_name(system.model.names[go.parentJoint])}",
                    f"g{i:03d}_{safe_path_name(go.name)}"]
            shown = np.array(browser.evaluate(f"pin_nh.placement({node!r})")).reshape(4, 4).T
            assert np.abs(shown - gdata.oMg[i].homogeneous).max() < 1e-4, (t, go.name)
    h, w = _pixels(start).shape[:2]
    assert _changed(start, no_robot) > 0.01 * h * w   # the WebGL canvas draws the robot
    assert _changed(start, end) > 0.005 * h * w       # and the robot moved
    assert browser.errors == [], browser.errors


def test_hostile_names_do_not_run_in_the_browser(browser, tmp_path):
    robot = _evil_robot(tmp_path)
    traj = SimpleNamespace(t=np.array([0.0, 1.0]), q=np.array([[0, 0, 1, 0, 1, 0], [1, 0, 0, 1.0, 0, 1]]))
    write_playback(tmp_path / "evil.html", robot, traj, title=EVIL)
    browser.errors.clear()
    browser.dialogs.clear()
    browser.open(tmp_path / "evil.html")
    browser.next_frames(3)
    assert browser.dialogs == [] and browser.errors == [], (browser.dialogs, browser.errors)
    title, overlay, robot_name, img = browser.evaluate(
        "[document.title, document.getElementById('pin-nh-scene').textContent,"
        " document.getElementById('pin-nh-robot').textContent, document.querySelectorAll('img').length]")
    assert title.startswith(EVIL) and overlay == EVIL and robot_name == f"({EVIL})" and img == 0


def test_browser_leaves_no_process_behind(wheel_run, tmp_path):
    exe = _chromium_or_skip()
    b = HeadlessChromium(exe, width=320, height=200)
    profile, pid = b.profile, b.pid
    assert profile_processes(profile)
    b.close()
    assert b.closed and not Path(profile).exists()
    for _ in range(50):  # the browser's helper processes exit with it; give them a moment
        if not profile_processes(profile):
            break
        time.sleep(0.1)
    assert profile_processes(profile) == []
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
