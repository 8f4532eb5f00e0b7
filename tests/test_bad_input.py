"""Bad input at the public entry points: a clear error naming the argument, never a value.

Each case asserts the exception type and that the message names the argument. Where the input
is a space (any string, any non-integral float, any NaN position...), hypothesis draws from it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from course_lib.core import rotations as rot
from course_lib.core import validate

FAST = settings(max_examples=40, deadline=None)


def raises(exc: type[Exception], name: str):
    """pytest.raises(exc) whose message must contain ``name`` literally."""
    return pytest.raises(exc, match=_literal(name))


def _literal(text: str) -> str:
    import re

    return re.escape(text)


non_finite = st.sampled_from([math.nan, math.inf, -math.inf])
not_numbers = st.one_of(st.text(max_size=5), st.none(), st.booleans(), st.just([1, "a"]))
non_integral = st.floats(allow_nan=False, allow_infinity=False).filter(lambda x: x != int(x))


# ---------------------------------------------------------------- the shared vocabulary


@FAST
@given(not_numbers)
def test_real_rejects_non_numbers_with_a_type_error(value):
    with raises(validate.ArgumentTypeError, "speed"):
        validate.real(value, "speed")


def test_argument_type_error_is_both_type_and_value_error():
    assert issubclass(validate.ArgumentTypeError, TypeError)
    assert issubclass(validate.ArgumentTypeError, ValueError)


@FAST
@given(non_finite)
def test_real_rejects_non_finite(value):
    with raises(ValueError, "lr"):
        validate.real(value, "lr")


@FAST
@given(st.one_of(non_integral, st.booleans(), st.text(max_size=3)))
def test_count_rejects_floats_bools_and_strings(value):
    with raises(validate.ArgumentTypeError, "epochs"):
        validate.count(value, "epochs")


def test_count_and_real_accept_numpy_scalars_and_keep_valid_values():
    assert validate.count(np.int64(3), "n") == 3 and type(validate.count(np.int64(3), "n")) is int
    assert validate.real(np.float32(0.5), "x") == 0.5
    with raises(ValueError, "in (0, 1]"):
        validate.real(0.0, "threshold", low=0.0, high=1.0, open_low=True)


def test_array_names_the_argument_and_the_shape():
    with raises(ValueError, "tool_xyz must have shape (3,)"):
        validate.array([1.0, 2.0], "tool_xyz", (3,))
    assert validate.array(np.zeros((2, 5, 3, 3)), "R", (..., 3, 3)).shape == (2, 5, 3, 3)
    with raises(ValueError, "R must have shape (..., 3, 3)"):
        validate.array(np.zeros((3, 4)), "R", (..., 3, 3))


def test_keys_rejects_unknown_keys_and_non_dicts():
    with raises(ValueError, "tool_xzy"):
        validate.keys({"tool_xzy": 1}, "options", ("tool_xyz", "bowl_xy"))
    with raises(validate.ArgumentTypeError, "options"):
        validate.keys("x", "options", ("tool_xyz",))


# ---------------------------------------------------------------- rotations


def test_huge_rotation_vector_raises_instead_of_a_nan_matrix():
    with raises(ValueError, "rotvec"):
        rot.rotvec_to_matrix([1e200, 0, 0])


@FAST
@given(st.floats(min_value=1e6 * 1.001, max_value=1e300))
def test_rotation_angles_beyond_the_bound_raise(angle):
    for func in (rot.rot_x, rot.rot_y, rot.rot_z):
        with raises(ValueError, "angle"):
            func(angle)
    with raises(ValueError, "rotvec"):
        rot.rotvec_to_matrix([0.0, -angle, 0.0])
    with raises(ValueError, "rpy"):
        rot.rpy_to_matrix([angle, 0.0, 0.0])


@FAST
@given(st.floats(min_value=1e151, max_value=1e300), st.integers(0, 5))
def test_huge_sixd_entries_raise_instead_of_a_non_rotation(big, k):
    d = np.array([1.0, 0, 0, 0, 1, 0])
    d[k] = big
    with raises(ValueError, "sixd"):
        rot.sixd_to_matrix(d)


@FAST
@given(st.floats(-1e150, 1e150).filter(lambda x: abs(x) > 1e-3))
def test_sixd_within_the_bound_is_a_rotation(scale):
    R = rot.sixd_to_matrix([scale, 0.5 * scale, 0, 0, 1, 0])
    rot.as_rotation_matrix(R)  # raises if not a rotation


@FAST
@given(st.floats(-1e3, 1e3), st.integers(0, 2))
def test_nearest_rotation_of_a_rank_one_matrix_raises(x, k):
    M = np.zeros((3, 3))
    M[k] = x  # rank ≤ 1
    with raises(ValueError, "M has rank"):
        rot.nearest_rotation(M)


@FAST
@given(not_numbers)
def test_angles_must_be_numbers(value):
    for func in (rot.rot_x, rot.rot_y, rot.rot_z):
        with raises(validate.ArgumentTypeError, "angle"):
            func(value)


def test_rot_x_rejects_a_numeric_string():
    with raises(validate.ArgumentTypeError, "angle"):
        rot.rot_x("0.5")


def test_shape_mismatches_name_both_arguments():
    with raises(ValueError, "angle (shape (3,))"):
        rot.axis_angle_to_matrix(np.tile([0.0, 0.0, 1.0], (2, 1)), [1.0, 2.0, 3.0])
    with raises(ValueError, "R1 (shape (2, 3, 3)) and R2 (shape (3, 3, 3))"):
        rot.geodesic_angle(np.stack([np.eye(3)] * 2), np.stack([np.eye(3)] * 3))


# ---------------------------------------------------------------- nets


def _net():
    from course_lib.core import nets

    return nets, nets.mlp([1, 4, 1], seed=0), np.linspace(0, 1, 12)[:, None]


@pytest.mark.parametrize("train", ["rprop", "cg"])
@pytest.mark.parametrize("shape", [(12,), (12, 3), (12, 1, 1)])
def test_targets_must_match_the_output_shape(train, shape):
    nets, model, x = _net()
    y = np.zeros(shape)
    fit = nets.train_rprop if train == "rprop" else nets.train_cg
    with raises(ValueError, "y must have shape (n, 1)"):
        fit(model, x, y)


@pytest.mark.parametrize("train", ["rprop", "cg"])
def test_inputs_must_match_the_model(train):
    nets, model, x = _net()
    fit = nets.train_rprop if train == "rprop" else nets.train_cg
    with raises(ValueError, "x must have shape (n, 1)"):
        fit(model, np.hstack([x, x]), x**2)
    with raises(ValueError, "x must have shape (n, 1)"):
        nets.predict(model, np.zeros((3, 2)))


@FAST
@given(st.one_of(non_integral, st.booleans(), st.text(max_size=2), st.none()))
def test_mlp_sizes_must_be_integers(width):
    from course_lib.core import nets

    with raises(validate.ArgumentTypeError, "sizes[1]"):
        nets.mlp([3, width, 1])


@pytest.mark.parametrize(
    "field,value",
    [
        ("epochs", math.nan),
        ("epochs", 2.5),
        ("epochs", -1),
        ("lr", math.nan),
        ("lr", 0.0),
        ("etas", (2, 0.5)),
        ("etas", (0.5,)),
        ("step_sizes", (1.0, 0.1)),
        ("step_sizes", (math.nan, 1.0)),
    ],
)
def test_rprop_config_fields(field, value):
    from course_lib.core import nets

    with raises(ValueError, field):
        nets.RpropConfig(**{field: value})


def test_unknown_loss_and_bad_weight_raise_before_training():
    nets, model, x = _net()
    with raises(ValueError, "loss"):
        nets.train_rprop(model, x, x, nets.RpropConfig(epochs=0), loss="mae")
    with raises(ValueError, "weight"):
        nets.train_rprop(model, x, x, weight=np.ones(5))


# ---------------------------------------------------------------- cell configs


@pytest.mark.parametrize(
    "field,value,exc",
    [
        ("area_size", (math.nan, 0.2, 0.2), ValueError),
        ("area_size", (0.35, 0.2, math.nan), ValueError),  # blamed start_height before
        ("area_centre", (math.nan, 0.45), ValueError),
        ("area_centre", (5.0, 5.0), ValueError),  # out of the arm's reach
        ("bowl_positions", (math.nan,), ValueError),
        ("bowl_positions", (), ValueError),
        ("speed", math.inf, ValueError),
        ("speed", "0.05", validate.ArgumentTypeError),
        ("hand_camera", (80.5, 60), validate.ArgumentTypeError),
        ("table_camera", (True, 60), validate.ArgumentTypeError),
        ("grasp_height", -0.01, ValueError),
        ("finger_open", math.nan, ValueError),
    ],
)
def test_jaco_config_names_the_field(field, value, exc):
    from course_lib.lr.cell import JacoConfig

    with raises(exc, field):
        JacoConfig(**{field: value})


@FAST
@given(st.floats(0.66, 1e6), st.floats(0, 2 * math.pi))
def test_jaco_config_refuses_areas_beyond_the_reach(distance, angle):
    from course_lib.lr.cell import JacoConfig

    centre = (distance * math.cos(angle), distance * math.sin(angle))
    with raises(ValueError, "out of its 0.65 m reach"):
        JacoConfig(area_centre=centre)


@pytest.mark.parametrize(
    "field,value,exc",
    [
        ("width", 2.9, validate.ArgumentTypeError),
        ("width", "160", validate.ArgumentTypeError),
        ("width", 0, ValueError),
        ("settle_steps", True, validate.ArgumentTypeError),
        ("ik_damping", math.inf, ValueError),
        ("ik_tol", math.nan, ValueError),
        ("standoff_mm", math.nan, ValueError),
        ("blob_threshold", 255.0, ValueError),
        ("noise", None, validate.ArgumentTypeError),
        ("antialias", "yes", validate.ArgumentTypeError),
    ],
)
def test_wh_cell_config_names_the_field(field, value, exc):
    from course_lib.wh.cell import WHCellConfig

    with raises(exc, field):
        WHCellConfig(**{field: value})


@pytest.mark.parametrize("field", ["image_px", "range_mm", "range_quantum_mm"])
def test_noise_model_fields_must_be_finite(field):
    from course_lib.wh.cell import NoiseModel

    with raises(ValueError, field):
        NoiseModel(**{field: math.nan})


def test_camera_names_the_size_not_the_gl_backend():
    import mujoco

    from course_lib.core import paths
    from course_lib.sim.render import Camera

    model = mujoco.MjModel.from_xml_path(str(paths.SIMS / "wh_cell.xml"))
    with raises(validate.ArgumentTypeError, "width"):
        Camera(model, "cam_left", 2.9, 120)
    with raises(validate.ArgumentTypeError, "width"):
        Camera(model, "cam_left", "160", 120)
    with raises(ValueError, "exceeds the model's offscreen framebuffer 640 × 480"):
        Camera(model, "cam_left", 641, 120)


def test_an_unreachable_start_pose_names_tool_xyz():
    from course_lib.lr.cell import JacoCell, JacoConfig

    with JacoCell(JacoConfig(area_size=(0.35, 0.20, 0.60)), render_table=False) as cell:
        with raises(ValueError, "out of the arm's reach"):
            cell.reset(tool_xyz=(0.2, 0.1, 0.6))
        cell.reset(tool_xyz=(0.2, 0.1, 0.25))  # reachable: no error


# ---------------------------------------------------------------- the Gymnasium environment


def test_predictor_cost_fields():
    from course_lib.lr.env import PredictorCost

    for kw, name in [
        ({"heights": (0.08, math.nan)}, "heights"),
        ({"success": 0.5}, "success"),
    ]:
        with raises(ValueError, name):
            PredictorCost(**kw)


@FAST
@given(st.one_of(non_finite, non_integral, st.booleans(), st.integers(max_value=0)))
def test_env_max_steps_must_be_a_positive_integer(value):
    from course_lib.lr.env import JacoGraspEnv

    with raises(ValueError, "max_steps"):
        JacoGraspEnv(max_steps=value)


@pytest.mark.parametrize("mode", ["human", "rgb_array_list", "ansi"])
def test_env_refuses_render_modes_it_lacks_also_through_gym_make(mode):
    import gymnasium as gym

    from course_lib.lr.env import JacoGraspEnv

    with raises(ValueError, "render_mode"):
        JacoGraspEnv(render_mode=mode)
    with raises(ValueError, "render_mode"):
        gym.make("course_lib/JacoGrasp-v0", render_mode=mode)


@pytest.fixture(scope="module")
def env():
    from course_lib.lr.env import JacoGraspEnv

    e = JacoGraspEnv(cost=lambda obs: 0.01)  # a cost that forgets the goal flag
    yield e
    e.close()


@FAST
@given(st.text(min_size=1, max_size=8).filter(lambda k: k not in ("tool_xyz", "bowl_xy")))
def test_reset_refuses_unknown_option_keys(env, key):
    with raises(ValueError, repr(key)):
        env.reset(options={key: (0.0, 0.0, 0.1)})


def test_reset_refuses_a_misspelt_key_and_a_non_dict(env):
    with raises(ValueError, "tool_xzy"):
        env.reset(options={"tool_xzy": (0.0, 0.0, 0.1)})
    with raises(validate.ArgumentTypeError, "options"):
        env.reset(options="x")


def test_step_refuses_bools_and_a_cost_without_a_goal_flag(env):
    env.reset(seed=0)
    for action in (True, np.bool_(False), 1.0, 27):
        with raises(ValueError, "action"):
            env.step(action)
    with raises(ValueError, "cost must return a pair (cost, goal)"):
        env.step(13)


# ---------------------------------------------------------------- loaders


def _loaders():
    from course_lib.core import saved_policies
    from course_lib.lr import long_range, success
    from course_lib.lr.grasp_map import GraspMap

    return {
        "success predictor": success.load_predictor,
        "Q-function policy": saved_policies.load_policy,
        "long-range controller": long_range.LongRangeController.load,
        "grasp map": GraspMap.load,
        "grasp-test set": success.load_grasp_tests,
    }


LOADERS = list(_loaders())


@pytest.mark.parametrize("artifact", LOADERS)
@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 truncated", b"not a zip at all"])
def test_unreadable_files_name_the_file_and_the_artifact(tmp_path, artifact, content):
    from course_lib.core.artifacts import ArtifactError

    path = tmp_path / "broken.npz"
    path.write_bytes(content)
    with raises(ArtifactError, f"{path} is not a readable .npz file (expected a {artifact})"):
        _loaders()[artifact](path)


@pytest.mark.parametrize("artifact", LOADERS)
def test_a_missing_file_names_the_artifact(tmp_path, artifact):
    with raises(FileNotFoundError, f"expected a {artifact}"):
        _loaders()[artifact](tmp_path / "nosuch.npz")


def test_swapped_policy_and_predictor_name_the_file():
    from course_lib.core.artifacts import ArtifactError
    from course_lib.lr import short_range

    with raises(ArtifactError, f"{short_range.POLICY_PATH} is not a valid success predictor"):
        short_range.load_src(policy=short_range.PREDICTOR_PATH, predictor=short_range.POLICY_PATH)
    with raises(ArtifactError, f"{short_range.PREDICTOR_PATH} is not a Q-function policy"):
        _loaders()["Q-function policy"](short_range.PREDICTOR_PATH)


def _copy_with(tmp_path, source, change):
    with np.load(source, allow_pickle=False) as f:
        arrays = dict(f)
    change(arrays)
    path = tmp_path / source.name
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    "source,artifact",
    [
        ("lr_predictor.npz", "success predictor"),
        ("lr_src_policy.npz", "Q-function policy"),
        ("lrc_weights.npz", "long-range controller"),
    ],
)
def test_nan_weights_are_refused_at_load(tmp_path, source, artifact):
    from course_lib.core import paths
    from course_lib.core.artifacts import ArtifactError

    def poison(arrays):
        key = next(k for k in arrays if k not in ("metadata", "history", "actions", "low", "high"))
        arrays[key] = np.full_like(arrays[key], np.nan)

    path = _copy_with(tmp_path, paths.DATA / source, poison)
    with raises(ArtifactError, f"{path} is not a valid {artifact}"):
        _loaders()[artifact](path)


def test_bad_json_and_wrong_shapes_name_the_file(tmp_path):
    from course_lib.core import paths
    from course_lib.core.artifacts import ArtifactError

    def bad_json(arrays):
        arrays["metadata"] = np.array("{not json")

    path = _copy_with(tmp_path, paths.DATA / "lr_predictor.npz", bad_json)
    with raises(ArtifactError, "metadata is not valid JSON"):
        _loaders()["success predictor"](path)

    def wrong_shape(arrays):
        arrays["p0"] = np.zeros((3, 3))

    path = _copy_with(tmp_path, paths.DATA / "lrc_weights.npz", wrong_shape)
    with raises(ArtifactError, "entry 'p0' must have shape (20, 2)"):
        _loaders()["long-range controller"](path)


def test_a_pickled_array_is_refused(tmp_path):
    from course_lib.core import paths
    from course_lib.core.artifacts import ArtifactError

    def pickled(arrays):
        arrays["x"] = np.array([{"evil": 1}], dtype=object)

    path = _copy_with(tmp_path, paths.DATA / "jaco_success_map.npz", pickled)
    with raises(ArtifactError, str(path)):
        _loaders()["grasp map"](path)


# ---------------------------------------------------------------- servo and the toy worlds


def test_recursive_motion_accepts_numpy_tolerances():
    from course_lib.core import servo

    run = servo.recursive_motion(lambda s: -s, lambda x: x, [1.0], tol=np.float32(1e-6))
    assert run.converged


@FAST
@given(st.one_of(non_finite, st.floats(max_value=0.0), st.text(max_size=3), st.booleans()))
def test_recursive_motion_tol_must_be_a_positive_number(tol):
    from course_lib.core import servo

    with raises(ValueError, "tol"):
        servo.recursive_motion(lambda s: -s, lambda x: x, [1.0], tol=tol)


@FAST
@given(st.one_of(non_finite, non_integral, st.booleans(), st.integers(max_value=-1)))
def test_recursive_motion_max_steps_must_be_a_count(max_steps):
    from course_lib.core import servo

    with raises(ValueError, "max_steps"):
        servo.recursive_motion(lambda s: -s, lambda x: x, [1.0], max_steps=max_steps)


def test_a_motion_of_the_wrong_size_is_blamed_on_the_mapping():
    from course_lib.core import servo

    with raises(ValueError, "mapping returned a motion of 2 entries for a start of 1"):
        servo.recursive_motion(lambda s: np.array([-s[0], 0.0]), lambda x: x, [1.0])


def test_largest_stable_rho_validates_before_it_multiplies():
    from course_lib.core import servo

    with raises(ValueError, "J_f (2, 3) and J_g (2, 3)"):
        servo.largest_stable_rho(np.ones((2, 3)), np.ones((2, 3)))
    with raises(validate.ArgumentTypeError, "J_f"):
        servo.largest_stable_rho([["a"]], [[1.0]])


@pytest.mark.parametrize(
    "make,name",
    [
        (lambda s: s.StepRule(rho=math.nan), "rho"),
        (lambda s: s.StepRule(caps=(math.inf,), parts=((0,),)), "caps[0]"),
        (lambda s: s.StepRule(caps=(1.0,), parts=((0.5,),)), "parts[0]"),
        (lambda s: s.as_vector("1.0", "start"), "start"),
    ],
)
def test_servo_fields(make, name):
    from course_lib.core import servo

    with raises(ValueError, name):
        make(servo)


@pytest.mark.parametrize(
    "make,name",
    [
        (lambda m: m.PanCamera(focal="400"), "focal"),
        (lambda m: m.PanCamera(noise=math.nan), "noise"),
        (lambda m: m.PanCamera(bearing=math.nan), "bearing"),
        (lambda m: m.PlanarCamera(work_range=(0.08, math.nan)), "work_range[1]"),
        (lambda m: m.FitConfig(hidden=2.5), "hidden"),
        (lambda m: m.FitConfig(iterations=math.nan), "iterations"),
        (lambda m: m.PanCamera().samples(2.0, np.random.default_rng(0)), "k"),
    ],
)
def test_mapping_world_fields(make, name):
    from course_lib.wh import toy_worlds

    with raises(ValueError, name):
        make(toy_worlds)


# ---------------------------------------------------------------- LR configs and helpers


@pytest.mark.parametrize(
    "field,value",
    [
        ("hidden", 30.5),
        ("epochs", math.nan),
        ("ensemble", True),
        ("threshold", math.nan),
        ("step_cost", math.inf),
        ("samples", 1),
        ("checks", 2.5),
        ("check_level", math.nan),
        ("seed", -1),
    ],
)
def test_success_config_fields(field, value):
    from course_lib.lr.success import SuccessConfig

    with raises(ValueError, field):
        SuccessConfig(**{field: value})


def test_success_helpers():
    from course_lib.lr import success

    with raises(ValueError, "step_cost"):
        success.cost(0.5, step_cost=math.nan)
    with raises(validate.ArgumentTypeError, "points"):
        success._points([["a", "b"]])
    with raises(ValueError, "sigma has 2 values, success 3"):
        success.accuracy([0.1, 0.9], [True, False, True])
    with raises(ValueError, "n"):
        success.success_map(lambda p: np.zeros(len(p)), n=2.5)


@pytest.mark.parametrize(
    "field,value",
    [
        ("n_pairs", 100.5),
        ("hidden", (20, 2.5)),
        ("epochs", math.nan),
        ("height", math.nan),
        ("area", (0.3, math.nan)),
        ("rows", 2.0),
        ("hold_offset", (math.nan, 0.0)),
        ("settle_tolerance", math.inf),
        ("max_move_time", math.nan),
    ],
)
def test_lrc_config_fields(field, value):
    from course_lib.lr.long_range import LRCConfig

    with raises(ValueError, field):
        LRCConfig(**{field: value})


@pytest.mark.parametrize(
    "make,name",
    [
        (lambda c: c.CombinedConfig(max_time=math.nan), "max_time"),
        (lambda c: c.CombinedConfig(activation=math.nan), "activation"),
        (lambda c: c.CombinedConfig(settle_first="no"), "settle_first"),
        (lambda c: c.CombinedConfig(height_condition=1), "height_condition"),
        (lambda c: c.Turntable(radius=math.nan), "radius"),
        (lambda c: c.Turntable(radius=0.05, phase=math.inf), "phase"),
        (lambda c: c.ImageNoise(sigma=math.nan), "sigma"),
        (lambda c: c.error_axes(2.5), "n_directions"),
        (lambda c: c.success_interval(2.5, 10), "successes"),
        (lambda c: c.success_interval(5, 3), "trials"),
        (lambda c: c.largest_safe_error([1.0, 2.0], [1.0, 1.0], level=math.nan), "level"),
    ],
)
def test_combined_fields(make, name):
    from course_lib.lr import combined

    with raises(ValueError, name):
        make(combined)


def test_wh_loaders_name_the_broken_file(tmp_path):
    from course_lib.core.artifacts import ArtifactError
    from course_lib.wh import results

    network, profiles = tmp_path / results.NETWORK.name, tmp_path / results.PROFILES.name
    (tmp_path / results.RESULTS.name).write_text('{"figures": {}}')
    network.write_bytes(b"not a zip at all")
    with raises(ArtifactError, f"{network} is not a readable .npz file (expected a WH network)"):
        results.load_network(tmp_path)
    with raises(FileNotFoundError, "expected a WH servo profiles"):
        results.load_results(tmp_path)
    entries = {k: np.zeros(2) for k in results.PROFILE_KEYS if k != "metadata"}
    np.savez(profiles, metadata="{}", **entries, pickled=np.array([{"a": 1}], dtype=object))
    with raises(ArtifactError, f"{profiles} is not a valid WH servo profiles"):
        results.load_results(tmp_path)  # an object array would need a pickle: refused


@pytest.mark.parametrize("seed", ["-1", "1.5", "x"])
def test_cli_refuses_a_bad_seed(seed, capsys):
    from course_lib import cli

    with pytest.raises(SystemExit) as exit_:
        cli.main(["reproduce", "mapping", "--seed", seed])
    assert (
        exit_.value.code == 2
        and "argument --seed: must be an integer ≥ 0" in capsys.readouterr().err
    )


def test_cli_bench_refuses_an_unknown_benchmark(capsys):
    from course_lib import cli

    assert cli.main(["bench", "--only", "nosuch"]) == 2
    assert "--only 'nosuch' matches no benchmark" in capsys.readouterr().err


# ---------------------------------------------------------------- the command line and the grader


def test_cli_address_needs_seeds(capsys):
    from course_lib import cli

    assert cli.main(["reproduce", "rotations", "--address", "127.0.0.1:6379"]) == 2
    assert "--address joins a Ray cluster for a sweep: give --seeds" in capsys.readouterr().err


def test_an_installed_course_refuses_to_update_its_artifacts(monkeypatch, tmp_path, capsys):
    from course_lib import cli, reproduce
    from course_lib.core import paths

    site = tmp_path / "site-packages"
    (site / "course_lib").mkdir(parents=True)
    monkeypatch.setattr(paths, "PACKAGE", site / "course_lib")  # as a wheel installs it
    monkeypatch.setattr(reproduce, "run", lambda *a, **k: pytest.fail("a section ran"))
    for extra in ([], ["--seeds", "0-1"]):
        assert cli.main(["reproduce", "mapping", "--update-artifacts", *extra]) == 2
        err = capsys.readouterr().err
        assert "is installed at" in err and "--out DIR" in err, err
    with raises(paths.CheckoutNotFound, "--update-artifacts"):
        paths.committed_data()


def test_a_single_section_takes_the_free_cores(monkeypatch):
    import os

    import torch

    from course_lib import cli, reproduce
    from course_lib.core import parallel

    seen = {}
    monkeypatch.setattr(os, "getloadavg", lambda: (15.0, 15.0, 15.0))  # a busy machine
    monkeypatch.delenv(parallel.ENV, raising=False)

    def run(*args, **kwargs):
        seen["threads"], seen["workers"] = torch.get_num_threads(), parallel.default_workers()
        return {"mapping": {}}

    monkeypatch.setattr(reproduce, "run", run)
    before = torch.get_num_threads()
    try:
        assert cli.main(["reproduce", "mapping"]) == 0
    finally:
        torch.set_num_threads(before)
        os.environ.pop(parallel.ENV, None)
    assert seen == {"threads": 1, "workers": 1}
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))  # an idle one: every core
    assert parallel.free_cores() == parallel.default_workers()
    monkeypatch.setenv(parallel.ENV, "3")  # the user's choice wins
    assert parallel.free_cores() == 3


@pytest.mark.parametrize("option", ["--notebook-timeout", "--case-timeout", "--cell-timeout"])
@pytest.mark.parametrize("value", ["inf", "nan", "0", "-5", "soon"])
def test_cli_grade_refuses_bad_time_limits(tmp_path, capsys, option, value):
    from course_lib import cli

    with pytest.raises(SystemExit) as exit_:
        cli.main(["grade", str(tmp_path), option, value])
    assert exit_.value.code == 2 and f"argument {option}: must be a" in capsys.readouterr().err


def test_grader_limits_and_cases(monkeypatch, tmp_path):
    from course_lib.course import batch_grade, grading

    monkeypatch.setenv(grading.CASE_TIMEOUT_ENV, "inf")
    with raises(ValueError, grading.CASE_TIMEOUT_ENV):
        grading.case_timeout()
    with raises(ValueError, "cell_timeout"):
        batch_grade.grade_folder(tmp_path, cell_timeout=math.inf)
    with raises(ValueError, "cases must be a non-empty sequence of Case"):
        grading.check_function("x", "notfn", [])
    with raises(validate.ArgumentTypeError, "cases[0]"):
        grading.check_function("x", len, [(1, 2)])
    with raises(validate.ArgumentTypeError, "compare"):
        grading.check_function("x", len, [grading.Case(((),), 0)], compare="close")


def test_a_predicted_number_in_a_string_fails():
    from course_lib.course.checks import ch01

    right = ch01.check_predicted_chord(lambda g: 2 * np.cos(np.radians(g) / 4), quiet=True)
    assert right.passed
    as_text = ch01.check_predicted_chord(lambda g: str(2 * np.cos(np.radians(g) / 4)), quiet=True)
    assert not as_text.passed


def test_grade_outside_a_checkout_names_the_option(monkeypatch, tmp_path):
    from course_lib.core import paths
    from course_lib.course import batch_grade

    (tmp_path / "sub" / "alice").mkdir(parents=True)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(paths, "PACKAGE", tmp_path / "site" / "course_lib")
    with pytest.raises(paths.CheckoutNotFound, match=r"no checkout .* \(--solutions DIR\)$"):
        batch_grade.grade_folder(tmp_path / "sub")


def test_broken_kept_work_falls_back_naming_the_file(monkeypatch, tmp_path, capsys):
    from course_lib.course import workbook

    monkeypatch.setenv(workbook.WORK_ENV, str(tmp_path))
    workbook.save_arrays("net", "05", w=np.zeros(3))
    (tmp_path / "net.npz").write_bytes(b"PK\x03\x04 truncated")
    assert workbook.load_arrays("net") is None
    assert f"{tmp_path / 'net.npz'} is not a readable .npz file" in capsys.readouterr().out
    workbook.save_function("kept", test_broken_kept_work_falls_back_naming_the_file, "05")
    (tmp_path / "kept.json").write_text("{truncated")
    assert workbook.load_function("kept", abs) is abs
    assert "does not load (JSONDecodeError" in capsys.readouterr().out
