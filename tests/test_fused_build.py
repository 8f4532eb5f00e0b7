"""Building and loading the fused NFQ kernel (course_lib.core.fused_rprop): the cold build a fit
makes with a warning, each fallback (no compiler, a failed compile, an unwritable cache,
COURSE_LIB_FUSED=0), two processes building at once, stale builds, the build-kernel command,
the provenance line, and the AVX2 and native builds' bits."""

import logging
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from course_lib import cli
from course_lib.core import artifacts, fused_rprop, q_mlp
from course_lib.core.nets import RpropConfig

needs_cc = pytest.mark.skipif(
    shutil.which(os.environ.get("CC", "cc")) is None, reason="no C compiler here"
)


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """An empty kernel cache, and library() resolved afresh (restored afterwards)."""
    monkeypatch.setenv("COURSE_LIB_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("COURSE_LIB_FUSED", raising=False)
    fused_rprop.library.cache_clear()
    yield tmp_path / "cache"
    fused_rprop.library.cache_clear()


def fit_bits(lib, threads=2):
    """A 4100-pattern fit's weights and losses, as bytes (2 threads: 2 chunks of blocks). Each
    input comes twice, with targets on either side of the network's output, so the first
    gradient is rounding noise, whose signs (all that Rprop uses) change with any sum's order."""
    rng = np.random.default_rng(4100)
    q = q_mlp.QFunction(q_mlp.directions_3d(), [-1, -1, 0], [1, 1, 0.2], (20, 20), 2)
    half = q.inputs(rng.uniform(-1, 1, (2050, 3)), rng.integers(27, size=2050))
    with torch.no_grad():
        out = q.model(half)[:, 0].numpy()
    x = np.concatenate([half.numpy()] * 2)
    y = np.concatenate([out + 0.1, out - 0.1]).astype(np.float32)
    params = torch.nn.utils.parameters_to_vector(q.model.parameters()).detach().numpy().copy()
    history = fused_rprop.fit(
        lib, [x.shape[1], 20, 20, 1], params, x, y, 20, True, 0.1, (0.5, 1.2), (1e-6, 50.0),
        threads,
    )  # fmt: skip
    return params.tobytes() + history.tobytes()


@needs_cc
def test_a_fit_without_a_built_kernel_warns_then_builds_it_and_removes_stale_builds(
    fresh, caplog, capsys
):
    fresh.mkdir(parents=True)
    old = [fresh / "fused_rprop-4c5b3781823cdaed.so", fresh / "fused_rprop-000000000000-1.so"]
    for path in old:
        path.write_bytes(b"an older kernel")
    with caplog.at_level(logging.WARNING, "course_lib"):
        lib = fused_rprop.library()
    assert lib is not None
    assert "no fused NFQ kernel is built" in caplog.text and "build-kernel" in caplog.text
    err = capsys.readouterr().err
    assert "building the fused NFQ kernel (native)" in err and "built " in err
    assert "removed 2 stale build(s)" in err and not any(p.exists() for p in old)
    assert [p.name for p in fresh.glob("*.so")] == [fused_rprop.find().name]
    caplog.clear()
    fused_rprop.library.cache_clear()  # a new process: it finds the build and says nothing
    assert fused_rprop.library() is not None and not caplog.text
    assert "building" not in capsys.readouterr().err


def test_no_compiler_means_torch_fits_with_a_warning(fresh, monkeypatch, caplog):
    monkeypatch.setenv("CC", "no-such-compiler-cc")
    with caplog.at_level(logging.WARNING, "course_lib"):
        assert fused_rprop.library() is None
    assert "no C compiler: CC=no-such-compiler-cc is not found" in caplog.text
    assert fused_rprop.describe() == "torch (no C compiler: CC=no-such-compiler-cc is not found)"
    assert artifacts.versions()["nfq_fit"] == fused_rprop.describe()
    q, reference = (q_mlp.QFunction(np.eye(3), [-1], [1], (5,), 1) for _ in range(2))
    x = q.inputs(np.linspace(-1, 1, 30)[:, None], np.arange(30) % 3)
    y = torch.linspace(0.1, 0.9, 30)
    history = q.fit(x, y, RpropConfig(epochs=10))
    np.testing.assert_array_equal(history, reference._fit_torch(x, y, RpropConfig(epochs=10)))
    for k, w in q.weights().items():
        np.testing.assert_array_equal(w, reference.weights()[k])


@pytest.mark.skipif(shutil.which("false") is None, reason="no `false` command")
def test_a_compiler_that_fails_means_torch_fits_naming_the_failure(fresh, monkeypatch, caplog):
    monkeypatch.setenv("CC", "false")
    with caplog.at_level(logging.WARNING, "course_lib"):
        assert fused_rprop.library() is None
    assert "could not compile fused_rprop.c" in caplog.text and "exit status 1" in caplog.text
    assert fused_rprop.describe().startswith("torch (") and not list(fresh.glob("*.so"))


def test_course_lib_fused_0_turns_the_kernel_off_without_building(fresh, monkeypatch, caplog):
    monkeypatch.setenv("COURSE_LIB_FUSED", "0")
    with caplog.at_level(logging.WARNING, "course_lib"):
        assert fused_rprop.library() is None
    assert not caplog.text and not fresh.exists()
    assert fused_rprop.describe() == "torch (COURSE_LIB_FUSED=0)"


@needs_cc
def test_an_unwritable_cache_builds_for_the_process_only(fresh, monkeypatch, tmp_path, caplog):
    (tmp_path / "a_file").write_text("not a folder")
    monkeypatch.setenv("COURSE_LIB_CACHE", str(tmp_path / "a_file" / "cache"))
    with caplog.at_level(logging.WARNING, "course_lib"):
        lib = fused_rprop.library()
    assert lib is not None and "cannot be written" in caplog.text
    private = caplog.text.split("building in ")[1].split(" for this process")[0]
    assert not os.path.exists(private)  # removed once loaded
    monkeypatch.delenv("COURSE_LIB_CACHE")
    fused_rprop.library.cache_clear()
    assert fit_bits(lib) == fit_bits(fused_rprop.library())


CHILD = """
import sys, time
from course_lib.core import fused_rprop
time.sleep(max(0.0, float(sys.argv[1]) - time.time()))
print(fused_rprop.build())
"""


@needs_cc
def test_two_processes_building_at_once_compile_once(fresh):
    start = str(time.time() + 3.0)  # both call build() at this moment
    env = {**os.environ, "COURSE_LIB_CACHE": str(fresh)}
    children = [
        subprocess.Popen(
            [sys.executable, "-c", CHILD, start],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        for _ in range(2)
    ]
    outputs = [child.communicate(timeout=300) for child in children]
    assert [child.returncode for child in children] == [0, 0], outputs
    (path,) = {out.strip() for out, _ in outputs}
    assert [str(p) for p in fresh.glob("*.so")] == [path]
    assert sum("building the fused NFQ kernel" in err for _, err in outputs) == 1, outputs
    assert fused_rprop.load(Path(path)).nfq_fit is not None


@needs_cc
def test_the_avx2_and_the_native_build_give_the_same_bits(monkeypatch):
    """Every gradient sum has 16 lanes at either vector width, so GCC's AVX2 and AVX-512 builds
    add the same terms in the same order; on an AVX-512 processor native is the AVX-512 build.
    The check fails when the AVX2 build sums in 8 lanes (measured: other bits)."""
    if not fused_rprop.runs_here("x86-64-v3"):
        pytest.skip("this processor does not run x86-64-v3 (AVX2)")
    avx2 = fused_rprop.load(fused_rprop.build("x86-64-v3"))
    native = fused_rprop.library()
    assert native is not None
    assert fused_rprop.info(avx2)["target"].startswith(platform.machine() + " avx2: 32-byte")
    if " avx512f" in fused_rprop._cpu_flags() + " ":
        assert "avx512f: 64-byte" in fused_rprop.info(native)["target"]
    runs = [fit_bits(lib, threads) for lib in (avx2, native) for threads in (1, 3)]
    assert runs[1:] == runs[:1] * 3


@pytest.mark.parametrize("march", ["x86-64-v3", "x86-64-v4"])
def test_gcc_splits_no_vector_operation_of_the_kernel(march):
    """The vectors and register blocks fit the target: GCC lowers no vector operation piecewise
    (the AVX-512 blocks compiled for AVX2 gave 300 such warnings)."""
    gcc = shutil.which("gcc")
    if gcc is None or platform.machine() != "x86_64":
        pytest.skip("needs gcc on x86-64")
    done = subprocess.run(
        [gcc, "-O3", f"-march={march}", "-Werror=vector-operation-performance", "-S", "-o",
         os.devnull, str(fused_rprop.SOURCE)], capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]


@needs_cc
def test_build_kernel_command_builds_and_names_the_build(capsys, monkeypatch, tmp_path):
    assert cli.main(["build-kernel"]) == 0
    out = capsys.readouterr().out
    assert f"fused NFQ kernel (native): {fused_rprop.find()}" in out
    assert f"{fused_rprop.info(fused_rprop.library())['flags']}" in out
    (tmp_path / "a_file").write_text("not a folder")
    monkeypatch.setenv("COURSE_LIB_CACHE", str(tmp_path / "a_file" / "cache"))
    assert cli.main(["build-kernel"]) == 1  # built, but there is no cache to keep it in
    private = capsys.readouterr().out.split("(native): ")[1].split()[0]
    assert private.endswith(".so") and not os.path.exists(private)
    monkeypatch.delenv("COURSE_LIB_CACHE")
    monkeypatch.setenv("CC", "no-such-compiler-cc")
    assert cli.main(["build-kernel"]) == 1
    assert "NFQ fits will use torch operations" in capsys.readouterr().err
    with pytest.raises(ValueError, match="target must be one of"):
        fused_rprop.find("avx9000")
