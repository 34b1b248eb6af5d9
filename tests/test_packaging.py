"""An installed wheel (not the source tree) finds the shipped robots and runs the default scene."""
import os
import subprocess
import sys
import zipfile

import pytest


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), root],
                   check=True, timeout=300, capture_output=True)
    (whl,) = out.glob("pin_nh-*.whl")
    return whl


def test_wheel_contains_the_robots(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "pin_nh/robots/rolling_wheel/rolling_wheel.urdf" in names
    assert "pin_nh/robots/rolling_wheel/rolling_wheel.toml" in names
    assert not any(n.startswith("robots/") for n in names)


def test_installed_wheel_runs_the_default_scene(wheel, tmp_path):
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(wheel)],
                   check=True, timeout=300, capture_output=True)
    code = ("import pin_nh, pathlib; import pin_nh.model as m; "
            "assert str(m.robots_dir()).startswith(%r), m.robots_dir(); "
            "tr = pin_nh.get_scene('rolling_wheel').run(T=0.1); print(tr.status, len(tr))" % str(site))
    env = dict(os.environ, PYTHONPATH=str(site))
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["ok", "11"]
