# The course's commands. Everything installs into .venv from environment.txt.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
# matplotlib's headless backend belongs to the tests and reproduce only: set per recipe, so that
# make lab's kernels draw inline figures.
LAB_ARGS ?= notebooks/

.PHONY: test test-kernels test-browser reproduce lab release book clean-venv

$(STAMP): environment.txt pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -r environment.txt
	$(PY) -m pip install --quiet --no-deps -e .
	$(PY) -m course_lib build-kernel || echo "(the course runs without it, slower)"
	touch $(STAMP)

## make test: style, unit tests and every notebook (solutions and student versions) under nbmake
test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy course_lib
	$(PY) -m course_lib release --check
	MPLBACKEND=Agg $(PY) -m pytest -n 2 --nbmake --nbmake-timeout=300 tests notebooks solutions
	$(MAKE) --no-print-directory test-kernels

## make test-kernels: the unit tests again on other arithmetic for torch: ATen's portable kernels
## (ATEN_CPU_CAPABILITY=default: no AVX2/AVX-512 paths) and MKL's reproducible mode
## (MKL_CBWR=COMPATIBLE), each of which rounds sums differently from the default on Intel and AMD
## processors alike (MKL_ENABLE_INSTRUCTIONS moves no bit on AMD), so a test that hangs on the
## last bit fails here. tests/kernel_guard.py first shows that KERNEL_ENV moves the bits of a
## small torch fit on this processor, and stops the target if it does not.
## Not repeated: tests that run no torch arithmetic of their own (tooling, physics, closed forms in
## NumPy, argument checks), since these settings change only PyTorch's kernels.
KERNEL_SKIP := test_lab_environment test_wheel test_nbgrader test_grade_cli test_release \
	test_sweep test_animation test_grading test_paths test_readme_figures test_bad_input \
	test_rotations test_ibvs test_wh_cell test_jaco_cell test_cobweb test_rotation_figures \
	test_mapping_figures test_policy_map test_threshold_view test_camera_error \
	test_kernel_guard test_fused_build test_book test_layers test_threads test_arithmetic test_workbook
# course_lib.core.arithmetic's "generic" (a sweep's second arithmetic); tests/test_kernel_guard.py
# fails when the two differ
KERNEL_ENV := ATEN_CPU_CAPABILITY=default MKL_CBWR=COMPATIBLE
test-kernels: $(STAMP)
	$(PY) tests/kernel_guard.py $(KERNEL_ENV)
	MPLBACKEND=Agg $(KERNEL_ENV) $(PY) -m pytest -n 2 -q -p no:cacheprovider \
		$(foreach t,$(KERNEL_SKIP),--ignore=tests/$(t).py) tests

## make reproduce: the papers' protocols at full size; report under reports/
reproduce: $(STAMP)
	MPLBACKEND=Agg $(PY) -m course_lib reproduce all

## make test-browser: run two chapters in headless Chromium through make lab's JupyterLab
test-browser: $(STAMP)
	MPLBACKEND=Agg $(PY) -m pytest -p no:cacheprovider tests_browser

## make lab: open the course in JupyterLab (inline figures even if the shell exports MPLBACKEND)
lab: $(STAMP)
	env -u MPLBACKEND $(VENV)/bin/jupyter lab $(LAB_ARGS)

## make book: the course as a website in _build/html/ (open _build/html/index.html): every
## chapter executed from solutions/ through jupyter-cache (_build/.jupyter_cache), so a rebuild
## reruns only the chapters whose code changed; a chapter that fails fails the build with its
## traceback. Inline figures: MPLBACKEND is cleared as for make lab.
book: $(STAMP)
	env -u MPLBACKEND $(VENV)/bin/sphinx-build -W --keep-going -b html -c book -d _build/doctrees . _build/html
	@echo "book: open _build/html/index.html"

## make release: regenerate notebooks/ from solutions/
release: $(STAMP)
	$(PY) -m course_lib release

clean-venv:
	rm -rf $(VENV)
