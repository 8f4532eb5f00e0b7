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

from course_lib.core import paths

ROOT = paths.checkout_root(Path(__file__).parent)

SCRIPT = r"""
import hashlib, json, sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import course_lib
from course_lib.core import paths, servo
from course_lib import reproduce
from course_lib.lr.cell import JacoCell, JacoConfig
from course_lib.wh.cell import WHCell, WHCellConfig
from course_lib.course.checks import ch03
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
from course_lib import cli  # an installed course refuses to overwrite its own files
assert cli.main(["reproduce", "jaco-cell", "--update-artifacts"]) == 2
assert digest() == committed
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

    installed = site / "course_lib"
    tracked = run("git", "ls-files", "course_lib", "sims", cwd=ROOT).stdout.split()
    shipped = {str(p.relative_to(site)) for p in installed.rglob("*") if p.is_file()}
    wanted = {f"course_lib/sims/{f[5:]}" if f.startswith("sims/") else f for f in tracked}
    assert wanted <= shipped, f"missing from the wheel: {sorted(wanted - shipped)}"

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = run(python, "-c", textwrap.dedent(SCRIPT), cwd=elsewhere)
    assert '"obs": 6' in done.stdout, done.stdout
    assert not (installed / "reports").exists() and not (site / "reports").exists()
    data = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in paths.DATA.iterdir()}
    assert data == {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in (installed / "data").iterdir()
    }

    # a checkout-only command (here through the wheel's console script) says so instead of
    # passing on nothing
    script = tmp_path / "venv" / "bin" / "course-lib"
    check = run(script, "release", "--check", cwd=elsewhere, check=False)
    assert check.returncode == 2 and "no checkout of the course" in check.stderr, check.stderr


def _third_party_imports() -> set[str]:
    """Top-level modules imported anywhere in course_lib that are neither stdlib nor course_lib."""
    import ast

    names = set()
    for path in (ROOT / "course_lib").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != "course_lib"}


def test_dependencies_cover_the_imports_and_the_pins():
    """Every third-party import is declared (in dependencies or an optional extra), with a lower
    bound that environment.txt's pin satisfies."""
    from importlib.metadata import packages_distributions

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = [r for group in project.get("optional-dependencies", {}).values() for r in group]
    declared = {
        canonicalize_name(Requirement(r).name): Requirement(r)
        for r in [*project["dependencies"], *extras]
    }
    dists = packages_distributions()
    for module in sorted(_third_party_imports()):
        owners = {canonicalize_name(d) for d in dists.get(module, [])}
        assert owners & set(declared), (
            f"course_lib imports {module} ({owners}): in neither dependencies nor an extra"
        )
    pins = {}
    for line in (ROOT / "environment.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version.strip()
    for name, req in declared.items():
        assert name in pins, f"{name} is a dependency but not pinned in environment.txt"
        assert req.specifier.contains(pins[name]), f"environment.txt's {name} {pins[name]} vs {req}"
