"""Bad input: a specific exception from the Python API, a one-line message and exit code 2 from
the CLI (no traceback unless --debug), and the message names what is wrong and what is valid."""
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pin_nh.cases.bad_input import MESH_URDF, SCENE_EDITS, WHEEL_TOML, write_bad_scenes
from pin_nh.cli import main
from pin_nh.constraints import RollingContact, SkateContact
from pin_nh.dynamics import ConstrainedSystem
from pin_nh.errors import InputError, ModelError, SceneError
from pin_nh.expressions import compile_expression
from pin_nh.integrators import make_integrator
from pin_nh.model import Robot, robots_dir
from pin_nh.scene import get_scene, load_scene
from pin_nh.simulate import simulate
from pin_nh.stabilizers import make_stabilizer

@pytest.fixture(scope="module")
def bad_scenes(tmp_path_factory):
    return write_bad_scenes(tmp_path_factory.mktemp("bad_scenes"))


def run_cli(capsys, *argv, out=None):
    """Run ``pin-nh run`` in-process; return (exit code, stderr)."""
    args = ["run", *argv, "--quiet"]
    if out is not None:
        args += ["--out", str(out)]
    try:
        rc = main(args)
    except SystemExit as exc:   # argparse errors
        rc = exc.code
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("case,old,new,words", SCENE_EDITS, ids=[c[0] for c in SCENE_EDITS])
def test_bad_scene_gives_scene_error_and_one_line(case, old, new, words, bad_scenes, capsys, tmp_path):
    with pytest.raises(SceneError) as info:
        load_scene(bad_scenes[case])
    msg = str(info.value)
    for w in words:
        assert w in msg, f"{case}: {w!r} not in {msg!r}"
    rc, err = run_cli(capsys, str(bad_scenes[case]), out=tmp_path / "out")
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pin-nh: error:"), err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists()   # nothing half-written


@pytest.mark.parametrize("argv,words", [
    (["--dt", "0"], ["dt", "positive"]),
    (["--dt", "-0.1"], ["dt", "positive"]),
    (["--dt", "nan"], ["dt", "nan"]),
    (["--dt", "30"], ["dt = 30", "T = 20", "dt <= T"]),
    (["--T", "0"], ["T", "positive"]),
    (["--T", "-1"], ["T", "positive"]),
    (["--T", "inf"], ["T", "inf"]),
    (["--save-every", "0"], ["save_every", ">= 1"]),
    (["--stabilizer", "baumgarte", "--gamma", "-1"], ["gamma", ">= 0"]),
    (["--stabilizer", "baumgarte", "--energy"], ["velocity_correction"]),
], ids=lambda a: " ".join(a) if isinstance(a, list) and a and a[0].startswith("--") else None)
def test_bad_run_options(argv, words, capsys, tmp_path):
    rc, err = run_cli(capsys, "rolling_wheel", *argv, out=tmp_path / "out")
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pin-nh: error:"), err
    for w in words:
        assert w in err, f"{w!r} not in {err!r}"
    assert not (tmp_path / "out").exists()


def test_unknown_scene_lists_the_builtin_scenes(capsys):
    rc, err = run_cli(capsys, "rolling_whel")
    assert rc == 2 and "'rolling_whel'" in err and "rolling_wheel" in err
    assert len(err.strip().splitlines()) == 1
    with pytest.raises(SceneError, match="rolling_wheel"):
        get_scene("rolling_whel")
    with pytest.raises(SceneError, match="not found"):
        get_scene("/nonexistent/folder/scene.toml")


@pytest.mark.parametrize("option,bad,valid", [
    ("--integrator", "ab4", ["ab3", "rk4", "scipy:RK45"]),
    ("--stabilizer", "baumgarten", ["baumgarte", "none", "velocity_correction"]),
    ("--metric", "l2", ["mass", "euclidean"]),
])
def test_argparse_choices_list_the_valid_names(option, bad, valid, capsys):
    rc, err = run_cli(capsys, "rolling_wheel", option, bad)
    assert rc == 2
    last = err.strip().splitlines()[-1]
    assert f"invalid choice: '{bad}'" in last
    for v in valid:
        assert v in last


def _wheel():
    return Robot("builtin:rolling_wheel")


def test_api_exception_types():
    robot = _wheel()
    system = ConstrainedSystem(robot, [RollingContact(robot, "theta", 1.0)])
    q0, v0 = np.zeros(4), np.zeros(4)
    for q, v, what in [([0, 0, np.nan, 0], v0, "q0"), (q0, [0, np.inf, 0, 0], "v0"),
                       (np.zeros(3), v0, "q0"), (q0, np.zeros(5), "v0"), (q0, "fast", "v0")]:
        with pytest.raises(InputError, match=what):
            simulate(system, q, v, T=1.0, dt=0.1)
    for kw, what in [({"T": 0.0}, "T"), ({"T": -1.0}, "T"), ({"dt": 0.0}, "dt"), ({"dt": -1.0}, "dt"),
                     ({"dt": math.nan}, "dt"), ({"dt": 2.0}, "dt <= T"), ({"save_every": 0}, "save_every"),
                     ({"save_every": 1.5}, "save_every"), ({"check_every": 0}, "check_every"),
                     ({"integrator": "ab4"}, "ab3"),
                     ({"integrator": "scipy:Euler"}, "DOP853"), ({"stabilizer": "x"}, "baumgarte"),
                     ({"metric": "l2"}, "euclidean"), ({"stabilizer": "baumgarte", "gamma": math.inf}, "gamma"),
                     ({"stabilizer": "baumgarte", "gamma": "5"}, "gamma"), ({"integrator": None}, "ab3"),
                     ({"integrator": 4}, "rk4"), ({"energy": "yes"}, "True or False"), ({"t0": math.nan}, "t0"),
                     ({"integrator": "scipy:RK45", "rtol": -1.0}, "rtol"), ({"integrator": "scipy:RK45", "atol": 0.0}, "atol"),
                     ({"max_condition": -1.0}, "max_condition"), ({"max_condition": math.nan}, "max_condition")]:
        args = {"T": 1.0, "dt": 0.1, **kw}
        with pytest.raises(InputError, match=what):
            simulate(system, q0, v0, **args)
    # NumPy scalars are numbers too
    assert simulate(system, q0, v0, T=1.0, dt=0.1, save_every=np.int64(2), stabilizer="baumgarte",
                    gamma=np.float32(5.0)).status == "ok"
    with pytest.raises(InputError, match="rk4"):
        make_integrator("RK4")
    with pytest.raises(InputError, match="velocity_correction"):
        make_stabilizer("velocity-correction", make_integrator("rk4"))


@pytest.mark.parametrize("radius", [0.0, -0.5, math.nan, math.inf, "1"])
def test_api_bad_radius(radius):
    robot = _wheel()
    with pytest.raises(ModelError, match="radius"):
        RollingContact(robot, "theta", radius)


def test_api_unknown_names_list_valid_ones():
    robot = _wheel()
    with pytest.raises(ModelError, match="phi, theta, x, y"):
        RollingContact(robot, "wheel_joint", 1.0)
    with pytest.raises(ModelError, match="wheel"):
        SkateContact(robot, "blade")
    with pytest.raises(ModelError, match="non-zero 3-vector"):
        SkateContact(robot, "wheel", direction=(0.0, 0.0, 0.0))
    with pytest.raises(ModelError, match="freeflyer"):
        Robot("builtin:rolling_wheel", root_joint="floating")
    with pytest.raises(ModelError, match="not found"):
        Robot("builtin:no_such_robot")
    with pytest.raises(ModelError, match="phi, theta, x, y"):
        Robot("builtin:rolling_wheel", lock_joints=["psi"])


def test_api_radius_from_the_collision_cylinder_and_its_placement(tmp_path):
    """Without a radius the wheel link's collision cylinder gives it (as in scene files); a
    cylinder that is not centred on the joint, or not about its axis, is refused by name."""
    robot = Robot("builtin:diff_drive", root_joint="planar")
    assert RollingContact(robot, "wheel_left_joint").radius == 0.08
    assert RollingContact(robot, "caster_wheel_joint").radius == 0.04
    with pytest.raises(ModelError, match="give the radius"):
        from conftest import tilted_wheel_model
        RollingContact(tilted_wheel_model(), "wheel")
    urdf = (robots_dir() / "diff_drive" / "diff_drive.urdf").read_text()
    i = urdf.index('<link name="wheel_left_link">')
    j = urdf.index("</link>", i)
    block = urdf[i:j]
    k = block.index("<collision>")
    good = '<origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>'
    for bad, words in (('<origin xyz="0 0.01 0" rpy="1.5707963267948966 0 0"/>', ["xyz 0 0.01 0", "joint origin"]),
                       ('<origin xyz="0 0 0" rpy="0 0 0"/>', ["rpy 0 0 0", "axle"])):
        shifted = block[:k] + block[k:].replace(good, bad, 1)
        assert shifted != block
        (tmp_path / "bad.urdf").write_text(urdf[:i] + shifted + urdf[j:])
        r = Robot(str(tmp_path / "bad.urdf"), root_joint="planar")
        with pytest.raises(ModelError) as exc:
            RollingContact(r, "wheel_left_joint")
        assert all(w in str(exc.value) for w in words + ["wheel_left_link", "radius"]), str(exc.value)
        assert RollingContact(r, "wheel_left_joint", 0.08).radius == 0.08        # explicit: taken as given


def test_missing_mesh_is_a_model_error(tmp_path):
    urdf = tmp_path / "meshy.urdf"
    urdf.write_text(MESH_URDF)
    robot = Robot(urdf)           # loading dynamics does not need the meshes
    assert robot.nv == 1
    with pytest.raises(ModelError) as info:
        robot.geometry_model("visual")
    assert "meshy.urdf" in str(info.value)
    with pytest.raises(ModelError, match="collision, visual"):
        robot.geometry_model("colision")


@pytest.mark.parametrize("src", ["__import__('os')", "open('/etc/passwd')", "t.__class__", "[t]", "t if t else 1",
                                 "2**65", "(t+2)**(t+100)", "sin(t, 1)", "sin(x=t)", "exp(800)", "1/0", "t @ t",
                                 "x" * 600])
def test_expressions_escape_attempts(src):
    with pytest.raises(InputError):
        compile_expression(src)


def test_expression_failing_late_stops_the_run_as_diverged(tmp_path):
    """An input that overflows after the start is a runtime failure: the computed part is kept."""
    text = WHEEL_TOML.read_text().replace('"2*cos(t)"', '"exp(200*t)"')
    path = tmp_path / "late.toml"
    path.write_text(text)
    traj = load_scene(path).run(T=10.0, dt=0.01)
    assert traj.status == "diverged"
    assert len(traj) > 1 and np.all(np.isfinite(traj.q)) and np.all(np.isfinite(traj.v))
    traj.save(tmp_path / "out")


def _cli_subprocess(*argv, cwd):
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    return subprocess.run([sys.executable, "-m", "pin_nh", *argv], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=120)


def test_cli_process_exit_code_and_debug_traceback(tmp_path):
    p = _cli_subprocess("run", "rolling_wheel", "--T", "-1", "--quiet", cwd=tmp_path)
    assert p.returncode == 2
    assert p.stderr.strip() == "pin-nh: error: T must be a positive finite number, got -1.0"
    p = _cli_subprocess("--debug", "run", "rolling_wheel", "--T", "-1", "--quiet", cwd=tmp_path)
    assert p.returncode != 0 and "Traceback" in p.stderr and "InputError" in p.stderr


@pytest.mark.parametrize("case", ["malformed URDF", "not a URDF"])
def test_bad_urdf_gives_one_line_even_at_the_file_descriptor(case, bad_scenes, capfd, tmp_path):
    """The URDF parser (C++) prints its own console errors: a file that is not XML or not a
    <robot> is refused before it gets there."""
    try:
        rc = main(["run", str(bad_scenes[case]), "--quiet", "--out", str(tmp_path / "out")])
    except SystemExit as exc:
        rc = exc.code
    err = capfd.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("sub", ["", "deeper/folder"])
def test_output_folder_that_is_a_file_is_refused_before_the_run(sub, capsys, tmp_path):
    blocker = tmp_path / "taken"
    blocker.write_text("not a folder")
    rc, err = run_cli(capsys, "rolling_wheel", "--T", "1", out=blocker / sub if sub else blocker)
    assert rc == 2 and "exists and is not a folder" in err and len(err.strip().splitlines()) == 1
    assert blocker.read_text() == "not a folder"


def test_expression_that_turns_complex_mid_run_ends_the_run_with_files(tmp_path):
    import pin_nh
    from pin_nh.scene import load_scene
    scene = pin_nh.get_scene("rolling_wheel")
    doc = {"robot": {"builtin": "rolling_wheel"},
           "contacts": [{"type": "rolling", "joint": "theta", "radius": 1.0}],
           "inputs": {"torque": {"theta": "(1 - t)**0.5"}},
           "integrator": {"method": "rk4", "dt": 0.01, "T": 2.0}}
    sc = load_scene(doc)
    traj = sc.run()
    assert traj.status == "diverged" and "not a real number" in traj.message
    assert 0.9 < traj.t[-1] < 1.01 and np.isfinite(traj.q).all()
    traj.save(tmp_path)
    assert pin_nh.Trajectory.load(tmp_path).status == "diverged"
    del scene


def test_step_counts_beyond_memory_or_lifetime_are_refused():
    import pin_nh
    scene = pin_nh.get_scene("rolling_wheel")
    with pytest.raises(pin_nh.InputError, match="save_every"):
        scene.run(T=1e9, dt=1.0)
    with pytest.raises(pin_nh.InputError, match="larger dt"):
        scene.run(T=1.0, dt=1e-300)


def test_infinite_condition_limit_still_writes_a_valid_summary(tmp_path):
    import json
    import math
    import pin_nh
    scene = pin_nh.get_scene("rolling_wheel")
    traj = pin_nh.simulate(scene.system(), scene.q0, scene.v0, T=0.1, dt=0.01, max_condition=math.inf)
    traj.save(tmp_path)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["condition"]["max_condition"] is None


@pytest.mark.parametrize("extra,match", [(["--html", "{tmp}"], "is a folder"),
                                         (["--html", "{tmp}/x.html", "--fps", "1e7"], "frames")])
def test_html_output_problems_are_refused_before_the_run(tmp_path, extra, match):
    import subprocess
    import sys
    args = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    res = subprocess.run([sys.executable, "-m", "pin_nh", "run", "rolling_wheel", "--T", "1", "--out",
                          str(tmp_path / "o"), "--quiet", *args], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert match in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "o" / "trajectory.npz").exists()


def test_an_unknown_name_in_a_torque_expression_lists_everything_allowed():
    doc = {"robot": {"builtin": "rolling_disk"}, "contacts": [{"type": "rolling", "joint": "spin", "radius": 0.3}],
           "inputs": {"torque": {"spin": "foo*t"}}}
    with pytest.raises(InputError) as info:
        load_scene(doc)
    msg = str(info.value)
    assert "torque.spin: unknown name 'foo'" in msg
    for name in ("t", "pi", "sin", "tanh", "min", "max", "clip", "q('joint')", "v('joint')"):
        assert name in msg.split("allowed: ")[1], name
