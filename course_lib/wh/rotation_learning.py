"""The same MLP trained to output each rotation parameterisation (WH §II-A, Table I).

The input is smooth in the rotation: the pinhole images of a few fixed 3-D points rotated by R
and seen from a camera in front of them (a stand-in for WH's image features). The target is p(R)
for one parameterisation p; a prediction becomes a rotation through p's ``decode`` (normalising
or projecting onto SO(3) where needed), and the test error is the geodesic angle to the true R.
Where p jumps inside the training range, the network has to fit a discontinuous function and
the error there is large (compare :mod:`course_lib.wh.rotation_continuity`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from course_lib.core import nets, validate
from course_lib.core import rotations as rot
from course_lib.core.progress import bar
from course_lib.wh.rotation_continuity import PARAMETERISATIONS, get, random_rotvecs_in_ball

# Four labelled, non-coplanar points (object frame, metres): the images of three already fix R
# (WH's uniqueness); the fourth adds redundancy.
POINTS = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (-0.6, -0.5, -0.4))


@dataclass(frozen=True)
class LearningConfig:
    """One learning run per parameterisation and motion range (sizes are the course's choice;
    the network's single hidden sigmoid layer of 100 units follows WH §III's 12×100×6)."""

    ranges_deg: tuple[float, ...] = (45.0, 180.0)  # motions: rotations by at most this angle
    n_train: int = 1000  # training motions per range
    n_test: int = 1000  # test motions per range (a fresh draw)
    near_deg: float = 5.0  # second test set: motions this close to the reference (the goal)
    hidden: tuple[int, ...] = (100,)  # hidden layer widths (WH: 100)
    activation: str = "sigmoid"  # hidden units (WH: sigmoid)
    epochs: int = 500  # full-batch Rprop epochs
    points: tuple[tuple[float, float, float], ...] = POINTS  # 3-D points, object frame
    distance: float = 4.0  # camera-to-object distance (m), along the optical axis
    focal: float = 4.0  # focal length in image-plane units (images span about ±1)
    names: tuple[str, ...] = field(default_factory=lambda: tuple(PARAMETERISATIONS))

    def __post_init__(self) -> None:
        validate.reals(
            self.ranges_deg, "ranges_deg", None, low=0, high=180, open_low=True, min_length=1
        )
        for f in ("n_train", "n_test", "epochs"):
            validate.count(getattr(self, f), f, low=1)
        validate.counts(self.hidden, "hidden", low=1, min_length=1)
        validate.choice(self.activation, "activation", sorted(nets.ACTIVATIONS))
        pts = validate.array(self.points, "points", (None, 3))
        if len(pts) < 3:
            raise ValueError(f"points must be ≥ 3 points of shape (k, 3), got {pts.shape}")
        radius = float(np.linalg.norm(pts, axis=1).max())
        validate.real(
            self.distance, "distance (beyond the points' radius)", low=radius, open_low=True
        )
        validate.real(self.near_deg, "near_deg", low=0, high=180, open_low=True)
        validate.positive(self.focal, "focal")
        if not isinstance(self.names, tuple | list):
            raise validate.ArgumentTypeError(f"names must be a tuple of names, got {self.names!r}")
        for n in self.names:
            get(n)


def images(R: np.ndarray, config: LearningConfig = LearningConfig()) -> np.ndarray:
    """Pinhole images (u, v) = f·(x, y)/z of the points at R·X + (0, 0, d): shape (..., 2k)."""
    R = rot.as_rotation_matrix(R)
    X = np.asarray(config.points) @ np.swapaxes(R, -1, -2)  # (..., k, 3): rows R·X_i
    z = X[..., 2] + config.distance
    uv = config.focal * X[..., :2] / z[..., None]
    return uv.reshape(uv.shape[:-2] + (-1,))


def sample_motions(n: int, max_angle_deg: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` rotations by at most ``max_angle_deg`` (rotation vectors uniform in that ball)."""
    return rot.rotvec_to_matrix(random_rotvecs_in_ball(n, np.deg2rad(max_angle_deg), rng))


@dataclass(frozen=True)
class Run:
    """One trained network's test result."""

    name: str
    range_deg: float
    errors_deg: np.ndarray  # geodesic test error per test motion
    test_angles_deg: np.ndarray  # rotation angle of each test motion
    near_errors_deg: np.ndarray  # geodesic error on the motions within near_deg of the reference
    near_angles_deg: np.ndarray  # their rotation angles
    loss: np.ndarray  # training loss per epoch

    @property
    def mean_deg(self) -> float:
        return float(self.errors_deg.mean())

    @property
    def median_deg(self) -> float:
        return float(np.median(self.errors_deg))

    @property
    def near_relative(self) -> float:
        """Mean of error / motion angle near the reference: ≥ 1 means the network's rotation is
        no closer to the truth than doing nothing (WH §II-B needs the direction right there)."""
        return float(np.mean(self.near_errors_deg / self.near_angles_deg))


def train_one(
    name: str,
    x_train: np.ndarray,
    R_train: np.ndarray,
    config: LearningConfig = LearningConfig(),
    seed: int = 0,
):
    """Train the course's MLP on (images → p(R)); returns (model, loss per epoch)."""
    p = get(name)
    model = nets.mlp([x_train.shape[-1], *config.hidden, p.size], config.activation, seed=seed)
    loss = nets.train_rprop(model, x_train, p.encode(R_train), nets.RpropConfig(config.epochs))
    return model, loss


def predict_rotations(name: str, model: torch.nn.Module, x: np.ndarray) -> np.ndarray:
    """The network's outputs mapped back to rotation matrices by the parameterisation's inverse."""
    return get(name).decode(nets.predict(model, x))


def _test(name: str, model, R: np.ndarray, config: LearningConfig):
    """(geodesic error, motion angle) in degrees for each test rotation."""
    predicted = predict_rotations(name, model, images(R, config))
    errors = np.rad2deg(rot.geodesic_angle(predicted, R))
    return errors, np.rad2deg(rot.geodesic_angle(R, np.eye(3)))


def run_learning(
    config: LearningConfig = LearningConfig(), seed: int = 0, progress: bool = False
) -> list[Run]:
    """Every parameterisation × range; the same motions, images and network init for each p."""
    runs: list[Run] = []
    jobs = [(r, n) for r in config.ranges_deg for n in config.names]
    if progress:
        jobs = bar(jobs, "learning", unit="net")
    data: dict[float, tuple] = {}
    for range_deg, name in jobs:
        if range_deg not in data:
            rng = np.random.default_rng([seed, int(round(range_deg * 1000))])
            R_train = sample_motions(config.n_train, range_deg, rng)
            R_test = sample_motions(config.n_test, range_deg, rng)
            R_near = sample_motions(config.n_test, min(config.near_deg, range_deg), rng)
            data[range_deg] = (R_train, R_test, R_near)
        R_train, R_test, R_near = data[range_deg]
        model, loss = train_one(name, images(R_train, config), R_train, config, seed)
        errors, angles = _test(name, model, R_test, config)
        near_errors, near_angles = _test(name, model, R_near, config)
        runs.append(Run(name, range_deg, errors, angles, near_errors, near_angles, loss))
    return runs


def error_table(runs: Sequence[Run]) -> dict[str, dict[float, float]]:
    """{parameterisation: {range: mean geodesic test error in degrees}}."""
    table: dict[str, dict[float, float]] = {}
    for r in runs:
        table.setdefault(r.name, {})[r.range_deg] = r.mean_deg
    return table
