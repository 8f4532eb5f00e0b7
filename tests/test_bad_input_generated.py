"""Bad input generated over the package: every config dataclass and every loader, found by walking
``course_lib``, so that a new config or loader is covered without anyone listing it here.

- A *config* is a frozen dataclass with a ``__post_init__`` or named ``*Config``/``*Protocol``.
  Each field whose default is a number, a bool or a tuple of numbers (or ``None`` under a number
  annotation) gets the bad values of its kind: 2.5, NaN, inf, −1, '3', None, True for a count;
  NaN, inf, −1, '3', None for a real; 'no', None, 1 for a flag; an entry replaced so for a tuple.
  Each must raise a ValueError or TypeError whose message names the field and the value. −1 is
  refused unless the field is signed (:data:`SIGNED`: a coordinate, an offset, a phase).
- A *loader* is a public function or classmethod named ``load*`` whose first parameter is a path
  (named ``path``, or with a path default). It is fed corrupted copies of a committed file (its
  default, or :data:`SAMPLES`): truncated, empty, the wrong kind of file, NaN in an entry, an
  entry missing, metadata that is no JSON object; each must raise FileNotFoundError, ValueError or
  TypeError naming the file. A loader reading a folder is listed in :data:`FOLDER_LOADERS`.

A config whose fields cannot be built from defaults needs an entry in :data:`EXAMPLES`; a loader
without a sample, an entry in :data:`SAMPLES`: the tests below fail until they have one.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
import pkgutil
import shutil
from pathlib import Path

import numpy as np
import pytest

import course_lib
from course_lib.core import paths


def _modules() -> list:
    found = []
    for info in pkgutil.walk_packages(course_lib.__path__, "course_lib."):
        if not info.name.endswith("__main__"):
            found.append(importlib.import_module(info.name))
    return found


MODULES = _modules()

# ---------------------------------------------------------------- configs


def _is_config(cls: type) -> bool:
    named = cls.__name__.endswith(("Config", "Protocol"))
    return cls.__dataclass_params__.frozen and ("__post_init__" in vars(cls) or named)


CONFIGS = sorted(
    {
        f"{obj.__module__}.{obj.__qualname__}": obj
        for mod in MODULES
        for obj in vars(mod).values()
        if isinstance(obj, type)
        and dataclasses.is_dataclass(obj)
        and obj.__module__ == mod.__name__
        and not obj.__name__.startswith("_")  # a check's private fake is no public config
        and _is_config(obj)
    }.items()
)

# valid values of the fields that have no default (the rest keep theirs)
EXAMPLES: dict[str, dict] = {
    "course_lib.lr.combined.Turntable": {"radius": 0.05},
    "course_lib.lr.combined.ImageNoise": {"sigma": 0.05},
    "course_lib.core.seeding.Streams": {"seed": 0, "names": {"a": 1}},
    "course_lib.lr.dqn_baseline.StateScaling": {
        "low": np.zeros(6),
        "high": np.ones(6),
        "space_low": -np.ones(6),
        "space_high": 2 * np.ones(6),
    },
    "course_lib.core.targets.Target": {
        "figure": "x",
        "op": ">=",
        "bound": 0.5,
        "label": "x at least 0.5",
    },
    "course_lib.lr.env.PredictorCost": {"success": lambda point: 0.5},
}

# fields where −1 is a valid value: coordinates, offsets, signed speeds and angles
SIGNED = {
    "course_lib.lr.combined.Turntable": {"centre", "angular_speed", "phase"},
    "course_lib.lr.long_range.LRCConfig": {"hold_offset"},
    "course_lib.lr.src_protocol.SRCProtocol": {"map_dx", "map_dy"},
    "course_lib.wh.protocol.WHConfig": {"new_goal", "outside_start"},
    "course_lib.wh.toy_worlds.PlanarCamera": {"target_x"},
    "course_lib.wh.toy_worlds.PanCamera": {"bearing"},
    "course_lib.lr.config.JacoConfig": {"area_centre"},
    "course_lib.core.targets.Target": {"bound"},
}

COUNT = {"2.5": 2.5, "nan": math.nan, "inf": math.inf, "-1": -1, "'3'": "3", "None": None}
COUNT["True"] = True
REAL = {"nan": math.nan, "inf": math.inf, "-1": -1.0, "'3'": "3", "None": None}
FLAG = {"'no'": "no", "None": None, "1": 1}


def _is_number(x) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def _bad_values(field: dataclasses.Field, default) -> dict[str, object]:
    """label → bad value for a field whose valid value is ``default``."""
    if isinstance(default, bool | np.bool_):
        return FLAG
    if isinstance(default, int | np.integer):
        return COUNT
    if _is_number(default):
        return REAL
    if default is None and isinstance(field.type, str):
        kind = field.type.replace(" ", "").split("|")
        if "int" in kind or "float" in kind:  # an optional number: None is allowed
            return {k: v for k, v in (COUNT if kind[0] == "int" else REAL).items() if k != "None"}
        return {}
    if isinstance(default, tuple) and default and all(_is_number(v) for v in default):
        entries = COUNT if all(isinstance(v, int | np.integer) for v in default) else REAL
        bad = {f"({k}, ...)": (v, *default[1:]) for k, v in entries.items() if k != "True"}
        return {**bad, "'abc'": "abc"}
    return {}


def _default(cls_name: str, field: dataclasses.Field):
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return EXAMPLES.get(cls_name, {}).get(field.name, dataclasses.MISSING)


def _field_cases() -> list:
    cases = []
    for name, cls in CONFIGS:
        for field in dataclasses.fields(cls):
            if not field.init:
                continue
            bad = _bad_values(field, _default(name, field))
            if field.name in SIGNED.get(name, ()):
                bad = {k: v for k, v in bad.items() if "-1" not in k}
            if bad:
                cases.append(pytest.param(name, cls, field.name, bad, id=f"{name}.{field.name}"))
    return cases


def _required(name: str, cls: type) -> dict:
    missing = [
        f.name
        for f in dataclasses.fields(cls)
        if f.init and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    given = EXAMPLES.get(name, {})
    assert set(missing) <= set(given), f"add valid {sorted(set(missing) - set(given))} to EXAMPLES"
    return {k: v for k, v in given.items() if k in missing}


def _shown(value) -> str:
    """How the value appears in a message: 'nan', 'inf', '-1', "'3'", 'None', ..."""
    if isinstance(value, tuple):
        return _shown(value[0])
    return repr(value) if isinstance(value, str) else str(value).replace(".0", "")


def test_discovery_finds_the_configs():
    found = {name for name, _ in CONFIGS}
    for name in ("NFQConfig", "WHConfig", "EvaluationProtocol", "JacoConfig", "RpropConfig"):
        assert any(n.endswith("." + name) for n in found), name
    assert len(_field_cases()) > 150


@pytest.mark.parametrize("name", [n for n, _ in CONFIGS])
def test_every_config_builds_from_its_defaults(name):
    cls = dict(CONFIGS)[name]
    cls(**_required(name, cls))


@pytest.mark.parametrize("name,cls,field,bad", _field_cases())
def test_every_numeric_field_refuses_bad_values(name, cls, field, bad):
    base = _required(name, cls)
    accepted, unclear = [], []
    for label, value in bad.items():
        try:
            cls(**{**base, field: value})
        except (ValueError, TypeError) as exc:
            text = str(exc)
            if field not in text or _shown(value) not in text:
                unclear.append(f"{label}: {type(exc).__name__}: {text}")
        else:
            accepted.append(label)
    assert not accepted, f"{name}({field}=...) accepted {accepted}"
    assert not unclear, f"{name}({field}=...): messages lack the field or the value: {unclear}"


# ---------------------------------------------------------------- loaders


def _path_parameter(fn) -> inspect.Parameter | None:
    params = list(inspect.signature(fn).parameters.values())
    if not params:
        return None
    first = params[0]
    if first.name in ("path", "root") or isinstance(first.default, Path):
        return first
    return None


def _loaders() -> dict[str, object]:
    found = {}
    for mod in MODULES:
        for name, obj in vars(mod).items():
            if name.startswith("_"):
                continue
            if inspect.isfunction(obj) and obj.__module__ == mod.__name__:
                candidates = [(name, obj)] if name.startswith("load") else []
            elif inspect.isclass(obj) and obj.__module__ == mod.__name__:
                candidates = [
                    (f"{name}.{attr}", getattr(obj, attr))
                    for attr, raw in vars(obj).items()
                    if attr.startswith("load") and isinstance(raw, classmethod | staticmethod)
                ]
            else:
                candidates = []
            for label, fn in candidates:
                if _path_parameter(fn) is not None:
                    found[f"{mod.__name__}.{label}"] = fn
    return found


# functions named load* that read no artifact
NOT_ARTIFACTS = {"course_lib.core.fused_rprop.load": "the compiled kernel (ctypes)"}
LOADERS = {k: v for k, v in _loaders().items() if k not in NOT_ARTIFACTS}
D = paths.DATA
# committed files for loaders without a path default
SAMPLES = {
    "course_lib.lr.success.load_predictor": D / "lr_predictor.npz",
    "course_lib.lr.success.load_grasp_tests": D / "lr_grasp_tests.npz",
    "course_lib.core.saved_policies.load_policy": D / "lr_src_policy.npz",
    "course_lib.lr.long_range.LongRangeController.load": D / "lrc_weights.npz",
    "course_lib.lr.grasp_map.GraspMap.load": D / "jaco_success_map.npz",
}
# loaders of a folder: the files each reads, and whether NaN is a valid value in them
FOLDER_LOADERS = {
    "course_lib.wh.results.load_results": {"wh_results.json": False, "wh_profiles.npz": True},
    "course_lib.wh.results.load_network": {"wh_network.npz": False},
}


def _npz_corruptions(sample: Path, nan_ok: bool = False) -> dict[str, object]:
    """label → bytes, or → dict of arrays to save, for a committed ``.npz``."""
    raw = sample.read_bytes()
    with np.load(sample, allow_pickle=False) as f:
        arrays = dict(f)
    data = [k for k, v in arrays.items() if k != "metadata" and v.dtype.kind == "f" and v.size > 1]
    out: dict[str, object] = {
        "truncated": raw[: len(raw) // 2],
        "empty": b"",
        "a JSON file": b'{"figures": {}}',
        "a .npy array": "npy",
        f"entry {data[0]!r} missing": {k: v for k, v in arrays.items() if k != data[0]},
    }
    if not nan_ok:
        out[f"NaN in {data[0]!r}"] = {**arrays, data[0]: np.full_like(arrays[data[0]], np.nan)}
    if "metadata" in arrays:
        out["metadata a JSON list"] = {**arrays, "metadata": np.array("[1, 2]")}
        out["metadata truncated"] = {**arrays, "metadata": np.array('{"config": ')}
    return out


def _json_corruptions(sample: Path) -> dict[str, object]:
    raw = sample.read_bytes()
    return {
        "truncated": raw[: len(raw) // 2],
        "empty": b"",
        "a JSON list": b"[1, 2]",
        "NaN": b"NaN",
        "an empty object": b"{}",
        "not UTF-8": b"\xff\xfe{",
    }


def _write(path: Path, content: object) -> None:
    if content == "npy":
        np.save(path.with_suffix(".npy"), np.zeros(3))
        path.with_suffix(".npy").rename(path)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        assert isinstance(content, dict)
        np.savez(path.with_suffix(""), **content)


def _corruptions(sample: Path, nan_ok: bool = False) -> dict[str, object]:
    if sample.suffix == ".npz":
        return _npz_corruptions(sample, nan_ok)
    assert sample.suffix == ".json", f"no corruptions for {sample.suffix} files: add them"
    return _json_corruptions(sample)


def _sample(name: str) -> Path:
    if name in SAMPLES:
        return SAMPLES[name]
    default = _path_parameter(LOADERS[name]).default
    found = isinstance(default, Path) and default.is_file()
    assert found, f"add a committed file to SAMPLES: {name}"
    return default


def _expect_named(call, path: Path) -> str | None:
    """None if ``call()`` raised naming ``path``, else what went wrong."""
    try:
        call()
    except (FileNotFoundError, ValueError, TypeError) as exc:
        return None if str(path) in str(exc) else f"{type(exc).__name__} without the file: {exc}"
    except Exception as exc:  # noqa: BLE001 (any other error is the finding)
        return f"{type(exc).__name__}: {exc}"
    return "accepted"


def test_discovery_finds_the_loaders():
    for name in (*SAMPLES, *FOLDER_LOADERS):
        assert name in LOADERS, name
    assert {"course_lib.lr.results.load_src", "course_lib.lr.short_range.load_src"} <= set(LOADERS)


@pytest.mark.parametrize("name", sorted(set(LOADERS) - set(FOLDER_LOADERS)))
def test_every_loader_names_a_broken_file(name, tmp_path):
    loader, sample = LOADERS[name], _sample(name)
    loader(sample)  # the committed file loads
    wrong = {}
    for label, content in _corruptions(sample).items():
        path = tmp_path / f"{len(wrong)}-{label.replace(' ', '_').replace(chr(39), '')}"
        path = path.with_suffix(sample.suffix)
        _write(path, content)
        wrong[label] = _expect_named(lambda path=path: loader(path), path)
    missing = tmp_path / f"nosuch{sample.suffix}"
    wrong["missing file"] = _expect_named(lambda: loader(missing), missing)
    wrong = {k: v for k, v in wrong.items() if v}
    assert not wrong, f"{name}: {wrong}"


@pytest.mark.parametrize("name", sorted(FOLDER_LOADERS))
def test_every_folder_loader_names_the_broken_file(name, tmp_path):
    loader, files = LOADERS[name], FOLDER_LOADERS[name]
    loader(paths.DATA)
    wrong = {}
    for file, nan_ok in files.items():
        for label, content in _corruptions(paths.DATA / file, nan_ok).items():
            folder = tmp_path / f"{file}-{len(wrong)}"
            folder.mkdir()
            for other in files:
                shutil.copy(paths.DATA / other, folder / other)
            _write(folder / file, content)
            wrong[f"{file}: {label}"] = _expect_named(lambda f=folder: loader(f), folder / file)
    wrong = {k: v for k, v in wrong.items() if v}
    assert not wrong, f"{name}: {wrong}"


def test_corruptions_are_what_they_say():
    """Each corrupted copy differs from the committed file (so a loader's refusal counts)."""
    sample = SAMPLES["course_lib.lr.success.load_predictor"]
    raw = sample.read_bytes()
    with np.load(sample, allow_pickle=False) as f:
        arrays = dict(f)
    for label, content in _corruptions(sample).items():
        if isinstance(content, dict):
            changed = set(content) != set(arrays) or any(
                not np.array_equal(content[k], arrays[k], equal_nan=False) for k in content
            )
            assert changed, label
        else:
            assert content != raw, label
