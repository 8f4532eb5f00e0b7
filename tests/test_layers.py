"""The package's imports run one way: core, vision → sim → wh, lr → reproduce → course → cli.

Every ``import`` in every module counts, those inside functions included: a lazy import is an
arrow all the same.
"""

import ast
from pathlib import Path

import pytest

import course_lib

ROOT = Path(course_lib.__file__).parent
LAYER = {"core": 0, "vision": 0, "sim": 1, "wh": 2, "lr": 2, "reproduce": 3, "course": 4, "cli": 5}
PAPERS = {"wh", "lr"}  # the two papers' packages never import each other


def package(module: str) -> str | None:
    """``course_lib.lr.cell`` → ``lr``; ``course_lib.cli`` → ``cli``; None outside the package."""
    parts = module.split(".")
    if parts[0] != "course_lib" or len(parts) < 2:
        return None
    return parts[1].removesuffix(".py")


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in ``path``, absolute, relative ones resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = ["course_lib", *path.relative_to(ROOT).with_suffix("").parts[:-1]]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(here[: len(here) - node.level + 1] + ([base] if base else []))
            names = [f"{base}.{a.name}" for a in node.names] if base == "course_lib" else [base]
            out += [(node.lineno, n) for n in names]
    return out


def arrows() -> list[str]:
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        src = rel.parts[0].removesuffix(".py") if len(rel.parts) > 1 else rel.stem
        if src not in LAYER:
            continue
        for line, module in imports(path):
            dst = package(module)
            if dst is None or dst not in LAYER or dst == src:
                continue
            if LAYER[dst] > LAYER[src] or (src in PAPERS and dst in PAPERS):
                bad.append(f"{rel}:{line} ({src}) imports {module} ({dst})")
    return bad


def test_no_import_runs_up_the_layers():
    assert arrows() == []


def test_the_check_sees_an_upward_arrow(tmp_path, monkeypatch):
    fake = tmp_path / "course_lib"
    (fake / "core").mkdir(parents=True)
    (fake / "core" / "x.py").write_text("def f():\n    from course_lib.lr import cell\n")
    monkeypatch.setattr(__import__(__name__), "ROOT", fake)
    assert arrows() == ["core/x.py:2 (core) imports course_lib.lr (lr)"]


@pytest.mark.parametrize(
    "module, expected", [("course_lib.lr.cell", "lr"), ("course_lib.cli", "cli"), ("numpy", None)]
)
def test_package(module, expected):
    assert package(module) == expected
