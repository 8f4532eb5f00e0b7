"""Which rotation parameterisations are continuous functions of the rotation? (WH §II-A, Table I)

A network is a smooth function of its input. If the sensor input changes smoothly with the pose,
the target the network must output has to change smoothly with the pose too, or no smooth
network can fit it near the break. This module measures that property.

The probe: for pairs of nearby rotations (R1, R2), the ratio

    ‖p(R1) − p(R2)‖ / angle(R1, R2)                                   (a difference quotient)

stays bounded (≈ 0.5 to 2) for a parameterisation p that is continuous there, and grows like
jump / separation where p jumps. :func:`probe` takes its largest value over pairs in three
neighbourhoods: the identity (WH's reference pose), pitch ±90° (gimbal lock of roll-pitch-yaw)
and rotations by 180° (where angle-axis, the rotation vector and the quaternion flip sign).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from course_lib.core import rotations as rot
from course_lib.core import validate


@dataclass(frozen=True)
class Parameterisation:
    """A network output for rotations: ``encode`` R → vector, ``decode`` vector → R.

    ``decode`` accepts any network output (normalising or projecting onto SO(3) where the
    parameterisation has constraints), so it is also how a prediction becomes a rotation.
    """

    name: str
    label: str
    components: tuple[str, ...]
    encode: Callable[[np.ndarray], np.ndarray]
    decode: Callable[[np.ndarray], np.ndarray]

    @property
    def size(self) -> int:
        return len(self.components)


def _normalised(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _encode_axis_angle(R: np.ndarray) -> np.ndarray:
    axis, angle = rot.matrix_to_axis_angle(R)
    return np.concatenate([axis, angle[..., None]], axis=-1)


def _decode_axis_angle(v: np.ndarray) -> np.ndarray:
    return rot.axis_angle_to_matrix(_normalised(v[..., :3]), v[..., 3])


PARAMETERISATIONS: dict[str, Parameterisation] = {
    p.name: p
    for p in [
        Parameterisation(
            "rpy", "roll-pitch-yaw", ("roll", "pitch", "yaw"), rot.matrix_to_rpy, rot.rpy_to_matrix
        ),
        Parameterisation(
            "zyz", "Z-Y-Z Euler", ("α", "β", "γ"), rot.matrix_to_zyz, rot.zyz_to_matrix
        ),
        Parameterisation(
            "axis_angle",
            "angle-axis",
            ("nx", "ny", "nz", "θ"),
            _encode_axis_angle,
            _decode_axis_angle,
        ),
        Parameterisation(
            "rotvec",
            "rotation vector",
            ("θnx", "θny", "θnz"),
            rot.matrix_to_rotvec,
            rot.rotvec_to_matrix,
        ),
        Parameterisation(
            "quaternion",
            "unit quaternion",
            ("w", "x", "y", "z"),
            rot.matrix_to_quaternion,
            lambda v: rot.quaternion_to_matrix(_normalised(v)),
        ),
        Parameterisation(
            "matrix",
            "rotation matrix",
            tuple(f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)),
            lambda R: rot.as_rotation_matrix(R).reshape(R.shape[:-2] + (9,)),
            lambda v: rot.nearest_rotation(v.reshape(v.shape[:-1] + (3, 3))),
        ),
        Parameterisation(
            "sixd",
            "6-D (Gram–Schmidt)",
            ("r11", "r21", "r31", "r12", "r22", "r32"),
            rot.matrix_to_sixd,
            rot.sixd_to_matrix,
        ),
    ]
}

NEIGHBOURHOODS = ("identity", "pitch ±90°", "180°")


def get(name: str) -> Parameterisation:
    if name not in PARAMETERISATIONS:
        raise ValueError(
            f"unknown parameterisation {name!r}; choose from {list(PARAMETERISATIONS)}"
        )
    return PARAMETERISATIONS[name]


@dataclass(frozen=True)
class ProbeConfig:
    """Sizes of the discontinuity probe (the course's choice; WH give no numbers)."""

    radius_deg: float = 5.0  # neighbourhood: rotations within this angle of a centre
    separation_deg: float = 1.0  # angle between the two rotations of each pair
    n_pairs: int = 4000  # pairs per neighbourhood
    through_centre: float = 0.25  # fraction of pairs whose midpoint is the centre itself
    threshold: float = 10.0  # a ratio above this counts as a jump (continuous ones stay ≤ ~2)

    def __post_init__(self) -> None:
        validate.real(self.radius_deg, "radius_deg", low=0, high=180, open_low=True)
        validate.real(
            self.separation_deg, "separation_deg", low=0, high=90, open_low=True, open_high=True
        )
        validate.count(self.n_pairs, "n_pairs", low=1)
        validate.real(self.through_centre, "through_centre", low=0, high=1)
        validate.positive(self.threshold, "threshold")


def random_unit_vectors(n: int, rng: np.random.Generator) -> np.ndarray:
    return _normalised(rng.normal(size=(n, 3)))


def random_rotvecs_in_ball(n: int, max_angle: float, rng: np.random.Generator) -> np.ndarray:
    """Rotation vectors uniform in the ball of radius ``max_angle`` (rotations by ≤ max_angle)."""
    return random_unit_vectors(n, rng) * (max_angle * rng.random(n) ** (1 / 3))[:, None]


def centres(neighbourhood: str, rng: np.random.Generator) -> np.ndarray:
    """Centres of a neighbourhood: I; pitch ±90°; 180° about x, y, z and three random axes."""
    if neighbourhood == "identity":
        return np.eye(3)[None]
    if neighbourhood == "pitch ±90°":
        return rot.rpy_to_matrix([[0, np.pi / 2, 0], [0, -np.pi / 2, 0]])
    if neighbourhood == "180°":
        axes = np.vstack([np.eye(3), random_unit_vectors(3, rng)])
        return rot.rotvec_to_matrix(np.pi * axes)
    raise ValueError(f"unknown neighbourhood {neighbourhood!r}; choose from {NEIGHBOURHOODS}")


def pairs_around(
    C: np.ndarray, radius: float, separation: float, n: int, through_centre: float, rng
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` pairs R1, R2 = M·exp(±separation/2 · u), M = C·exp(v), ‖v‖ ≤ radius; the first
    ``through_centre`` fraction has v = 0 (the pair passes through the centre)."""
    C = rot.as_rotation_matrix(C, "C").reshape(-1, 3, 3)
    which = np.arange(n) % len(C)
    v = random_rotvecs_in_ball(n, radius, rng)
    v[: int(round(through_centre * n))] = 0.0
    M = C[which] @ rot.rotvec_to_matrix(v)
    u = random_unit_vectors(n, rng) * (separation / 2)
    return M @ rot.rotvec_to_matrix(u), M @ rot.rotvec_to_matrix(-u)


def discontinuity_ratio(encode: Callable[[np.ndarray], np.ndarray], R1, R2) -> float:
    """max over pairs of ‖p(R1) − p(R2)‖ / angle(R1, R2)."""
    jump = np.linalg.norm(encode(R1) - encode(R2), axis=-1)
    return float(np.max(jump / rot.geodesic_angle(R1, R2)))


def one_at_a_time(encode: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    """An encoder of stacks (n, 3, 3) → (n, k) from one of a single matrix (a student's)."""

    def stacked(R: np.ndarray) -> np.ndarray:
        return np.array([np.asarray(encode(r), dtype=float) for r in np.asarray(R)])

    return stacked


def probe(
    config: ProbeConfig = ProbeConfig(),
    seed: int = 0,
    names=None,
    ratio=discontinuity_ratio,
    encoders: Mapping[str, Callable[[np.ndarray], np.ndarray]] | None = None,
) -> dict[str, dict[str, float]]:
    """{parameterisation: {neighbourhood: largest ratio}}; the same pairs for every p.
    ``ratio(encode, R1, R2)`` is the difference quotient's maximum and ``encoders[name]`` an
    encoder of stacks replacing ``name``'s (both replaceable for exercises)."""
    rng = np.random.default_rng(seed)
    pairs = {
        nb: pairs_around(
            centres(nb, rng),
            np.deg2rad(config.radius_deg),
            np.deg2rad(config.separation_deg),
            config.n_pairs,
            config.through_centre,
            rng,
        )
        for nb in NEIGHBOURHOODS
    }
    names = list(PARAMETERISATIONS) if names is None else names
    chosen = {n: (encoders or {}).get(n, get(n).encode) for n in names}
    return {n: {nb: ratio(chosen[n], *pairs[nb]) for nb in pairs} for n in names}


def range_ratios(
    max_angle_deg: float,
    config: ProbeConfig = ProbeConfig(),
    seed: int = 0,
    ratio=discontinuity_ratio,
) -> dict[str, float]:
    """Largest ratio of each parameterisation over pairs among rotations by ≤ ``max_angle_deg``
    (a quarter of the pairs through the identity, the rest anywhere in that range)."""
    if not 0 < max_angle_deg <= 180:
        raise ValueError(f"max_angle_deg must be in (0, 180], got {max_angle_deg}")
    rng = np.random.default_rng(seed)
    R1, R2 = pairs_around(
        np.eye(3),
        np.deg2rad(max_angle_deg),
        np.deg2rad(config.separation_deg),
        config.n_pairs,
        config.through_centre,
        rng,
    )
    return {n: ratio(p.encode, R1, R2) for n, p in PARAMETERISATIONS.items()}


def safe_outputs(
    max_angle_deg: float, config: ProbeConfig = ProbeConfig(), seed: int = 0
) -> set[str]:
    """The parameterisations whose measured ratio stays below the threshold on that range."""
    ratios = range_ratios(max_angle_deg, config, seed)
    return {n for n, r in ratios.items() if r <= config.threshold}


def parameter_path(name: str, centre, direction, angles_deg: np.ndarray) -> np.ndarray:
    """p(C·exp(t·u)) for t in ``angles_deg``: one row per t, one column per parameter."""
    u = np.asarray(direction, dtype=np.float64)
    u = u / np.linalg.norm(u)
    R = rot.as_rotation_matrix(centre, "centre") @ rot.rotvec_to_matrix(
        np.deg2rad(np.asarray(angles_deg, dtype=np.float64))[:, None] * u
    )
    return get(name).encode(R)
