"""The library as an instructor installs it: a wheel in a fresh venv, used outside the checkout.

The fresh venv gets the wheel without ``-e`` and without its dependencies (``--no-deps``); the
dependencies come from this environment's site-packages through a ``.pth`` line, so nothing is
downloaded and the checkout is never on ``sys.path``.
"""

import hashlib
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import tomllib
from pathlib import Path

import pytest
import setuptools

from course_lib import paths

ROOT = paths.checkout_root(Path(__file__).parent)

SCRIPT = r"""
import hashlib, json, sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import course_lib
from course_lib import paths, reproduce, servo
from course_lib.cells.jaco import JacoCell, JacoConfig
from course_lib.cells.wh import WHCell, WHCellConfig
from course_lib.checks import ch03
from course_lib.reproduce import jaco_cell

here = Path.cwd()
package = Path(course_lib.__file__).parent
assert package.is_relative_to(Path(sys.prefix)), (package, sys.prefix)
assert paths.SIMS == package / "sims" and (paths.SIMS / "jaco_scene.xml").is_file()

def digest():
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in paths.DATA.iterdir()}

committed = digest()
JacoCell(JacoConfig()).close()
WHCell(WHCellConfig()).close()
env = gym.make("course_lib/JacoGrasp-v0")
obs, _ = env.reset(seed=0)
obs, cost, terminated, truncated, _ = env.step(env.action_space.sample())
env.close()
check = ch03.check_largest_stable_rho(servo.largest_stable_rho, quiet=True)
assert check.passed, check

# a reduced reproduce section: the grasp-success map on a 3 x 2 grid
jaco_cell.STEP, jaco_cell.HALF, jaco_cell.N_PERTURB = 0.06, (0.06, 0.03), 2
figures = reproduce.run("jaco-cell", seed=0)["jaco-cell"]
assert (here / "reports" / "jaco-cell.md").is_file()
assert (here / "reports" / "artifacts" / "jaco_success_map.npz").is_file()
assert digest() == committed, "reproduce changed the installed artifacts"
print(json.dumps({"obs": len(obs), "cost": float(cost), "map_tests": figures.get("grasp_tests")}))
"""


def test_every_package_is_listed_in_pyproject():
    listed = set(
        tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]
    )
    found = set(setuptools.find_packages(str(ROOT), include=["course_lib*"]))
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"
    assert "course_lib.sims" in listed


@pytest.mark.slow
def test_wheel_in_a_fresh_venv(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("course_lib", "sims"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)

    def run(*cmd, cwd=tmp_path, check=True):
        done = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=300)
        if check:
            assert done.returncode == 0, f"{cmd}\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
        return done

    pip = (sys.executable, "-m", "pip", "--disable-pip-version-check")
    run(*pip, "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", "dist", str(src))
    (wheel,) = (tmp_path / "dist").glob("course_lib-*.whl")
    run(sys.executable, "-m", "venv", "--without-pip", "venv")
    python = tmp_path / "venv" / "bin" / "python"
    purelib = run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])")
    site = Path(purelib.stdout.strip())
    (site / "course_env.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    run(*pip, "--python", str(python), "install", "--no-deps", "--no-index", "-q", str(wheel))

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = run(python, "-c", textwrap.dedent(SCRIPT), cwd=elsewhere)
    assert '"obs": 6' in done.stdout, done.stdout
    installed = site / "course_lib"
    assert not (installed / "reports").exists() and not (site / "reports").exists()
    data = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in paths.DATA.iterdir()}
    assert data == {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in (installed / "data").iterdir()
    }

    # a checkout-only command says so instead of passing on nothing
    check = run(python, "-m", "course_lib", "release", "--check", cwd=elsewhere, check=False)
    assert check.returncode == 2 and "no checkout of the course" in check.stderr, check.stderr
