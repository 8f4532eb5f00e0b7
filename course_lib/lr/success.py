"""The grasp-success predictor σ(ι_x^H, ι_y^H) → [0, 1] and the cost it defines (LR §IV-B, §VI-A,B).

A grasp test is slow (descend, close, lift, look), so LR learn where grasps succeed once, from
real tests, and let the learned map stand in for a test after every step of reinforcement
learning: a 2–30–1 sigmoid MLP trained on 189 (hand-image point, success) pairs with Rprop for
1000 epochs (LR §VI-B). With a threshold θ = 0.95 it defines the cost (LR §VI-A)

    c(s') = 0 if σ(ι_x^H, ι_y^H) ≥ θ, else 0.01,

and σ ≥ θ is also the signal to close the fingers when the controller runs. The predictor is the
one owner of that decision: θ, the height range where σ's verdict counts (ours), and
:meth:`SuccessPredictor.grasp_now` ("close the fingers now?") live here, and the SRC's goal
(:class:`~course_lib.lr.env.PredictorCost`) and its grasp signal ask :func:`is_goal`.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from course_lib.core import artifacts, papers, validate
from course_lib.core.nets import RpropConfig, mlp, predict, train_rprop
from course_lib.core.step_training import StepRule, train_with_step
from course_lib.lr.types import Cell, HandObservation

THETA = 0.95  # θ (LR §VI-A): σ ≥ θ counts as success
STEP_COST = 0.01  # LR §VI-A: cost of a state below θ


@dataclass(frozen=True)
class SuccessConfig:
    """The predictor's settings; defaults are LR §VI-A,B's."""

    hidden: int = 30  # LR §VI-B: one hidden layer of 30 sigmoid units
    epochs: int = 1000  # LR §VI-B: 1000 Rprop epochs
    threshold: float = THETA  # θ (LR §VI-A): σ ≥ θ counts as success
    step_cost: float = STEP_COST  # LR §VI-A: cost of a state below the threshold
    ensemble: int = 1  # nets averaged into σ (LR: one); > 1 lowers σ where the nets disagree
    samples: int = papers.GRASP_TESTS  # LR §VI-B: grasp tests the predictor is trained on
    heldout: int = 200  # fresh grasp tests the held-out figures are measured on
    # ours: grasp tests drawn where the first fit's σ ≥ check_level, added before a refit
    # (:func:`fit_checked`); 0: LR's single fit on the uniform tests
    checks: int = 0
    check_level: float = 0.5
    seed: int = 0  # initial weights

    def __post_init__(self) -> None:
        for name in ("hidden", "epochs", "ensemble"):
            validate.count(getattr(self, name), name, low=1)
        validate.real(self.threshold, "threshold", low=0.0, high=1.0, open_low=True, open_high=True)
        validate.positive(self.step_cost, "step_cost")
        validate.count(self.samples, "samples", low=2)
        validate.count(self.heldout, "heldout")
        validate.count(self.checks, "checks")
        validate.real(self.check_level, "check_level", low=0.0, high=1.0, open_high=True)
        validate.count(self.seed, "seed")


def cost(sigma: np.ndarray | float, threshold: float = THETA, step_cost: float = STEP_COST):
    """LR §VI-A: c(s') = 0 where σ ≥ θ, else ``step_cost`` (elementwise)."""
    s = validate.array(sigma, "sigma")
    validate.real(threshold, "threshold", low=0.0, high=1.0, open_low=True)
    validate.positive(step_cost, "step_cost")
    c = np.where(s >= threshold, 0.0, step_cost)
    return float(c) if c.ndim == 0 else c


def check_heights(heights: tuple[float, float] | None) -> None:
    """ValueError unless ``heights`` is None or (low, high) with 0 < low < high (m), finite."""
    if heights is None:
        return
    low, high = validate.reals(heights, "heights", 2, low=0.0, open_low=True)
    if not low < high:
        raise ValueError(f"heights must be None or (low, high) with 0 < low < high, got {heights}")


def within_heights(tool_z: float, heights: tuple[float, float] | None, slack: float = 0.0) -> bool:
    """True if no height range is set or the tool height τ_z lies within it, widened by
    ``slack`` (m) at both ends: the one test of the height band, for σ's goal (no slack) and the
    combined system's hand-over (:data:`course_lib.lr.combined.BAND_SLACK`)."""
    return heights is None or bool(heights[0] - slack <= float(tool_z) <= heights[1] + slack)


def is_goal(
    sigma: float,
    tool: np.ndarray,
    threshold: float = THETA,
    heights: tuple[float, float] | None = None,
) -> bool:
    """LR §VI-A's goal, and the signal to close the fingers: σ ≥ θ; with ``heights`` (ours, m)
    only while the tool height τ_z lies in that range, the heights σ's grasp tests were made at
    (the image point alone does not say where on the rim the hand is higher or lower, since the
    hand camera is skewed)."""
    sigma = validate.real(sigma, "sigma (a success probability)", low=0.0, high=1.0)
    tool = validate.array(tool, "tool (τ_x, τ_y, τ_z in m)", (3,))
    validate.real(threshold, "threshold", low=0.0, high=1.0, open_low=True)
    check_heights(heights)
    return bool(sigma >= threshold) and within_heights(tool[2], heights)


def _points(points: ArrayLike) -> np.ndarray:
    p = validate.array(points, "points", finite=False)
    p = p.reshape(1, -1) if p.ndim == 1 else p
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must be (ι_x, ι_y) pairs, got shape {np.shape(points)}")
    if not np.isfinite(p).all():
        raise ValueError("points contain non-finite values (a missing detection is not a point)")
    return p


class SuccessPredictor:
    """σ: hand-image points (n × 2, in [−1, 1]²) → predicted success probability in [0, 1].

    With ``config.ensemble`` = k > 1, σ is the mean of k such nets trained from different
    initial weights (seeds ``seed … seed + k − 1``) on the same tests: where the data are thin
    the nets disagree and the mean stays below θ (ours; LR train one net).

    ``heights`` (m, ours): the τ_z range where σ's verdict counts (:func:`is_goal`); None: always.
    """

    def __init__(
        self,
        config: SuccessConfig = SuccessConfig(),
        heights: tuple[float, float] | None = None,
    ):
        if not isinstance(config, SuccessConfig):
            raise validate.ArgumentTypeError(f"config must be a SuccessConfig, got {config!r}")
        self.config = config
        self.heights = heights
        self.models = [
            mlp([2, config.hidden, 1], hidden="sigmoid", output="sigmoid", seed=config.seed + i)
            for i in range(config.ensemble)
        ]
        self.metadata: dict = {}

    def fit(
        self, points: np.ndarray, success: np.ndarray, step: StepRule | None = None
    ) -> np.ndarray:
        """Rprop on the squared error for ``config.epochs`` epochs (each net); returns the loss
        curve (the mean over the nets). ``step``: an Rprop step rule on numpy arrays (Chapter
        05's exercise, :func:`course_lib.core.step_training.train_with_step`) in place of
        ``torch.optim.Rprop``."""
        p = _points(points)
        y = _labels(success, "success").astype(float).reshape(-1, 1)
        if len(y) != len(p):
            raise ValueError(f"success must hold one 0/1 label per point: {len(y)} for {len(p)}")
        if step is not None:
            validate.function(step, "step", "an Rprop step rule")
        config = RpropConfig(epochs=self.config.epochs)
        if step is not None:
            return np.mean([train_with_step(m, p, y, step, config) for m in self.models], axis=0)
        return np.mean([train_rprop(m, p, y, config) for m in self.models], axis=0)

    def __call__(self, points: np.ndarray) -> np.ndarray | float:
        """σ at each point; a single (ι_x, ι_y) gives a float."""
        single = np.ndim(points) == 1
        p = _points(points)
        s = np.mean([predict(m, p)[:, 0] for m in self.models], axis=0)
        return float(s[0]) if single else s

    @property
    def heights(self) -> tuple[float, float] | None:
        """The τ_z range (m) where σ's verdict counts, or None (everywhere, as in LR)."""
        return self._heights

    @heights.setter
    def heights(self, heights: tuple[float, float] | None) -> None:
        check_heights(heights)
        self._heights = None if heights is None else (float(heights[0]), float(heights[1]))

    def grasp_now(self, observation: HandObservation) -> bool:
        """Close the fingers now? σ(ι^H) ≥ θ at a height where σ's verdict counts
        (:func:`is_goal`); False when the hand camera does not see the bowl."""
        if observation.hand is None:
            return False
        sigma = float(self(np.asarray(observation.hand, dtype=float)))
        return is_goal(sigma, observation.tool, self.config.threshold, self.heights)

    def cost(self, point: np.ndarray) -> float:
        """LR §VI-A's cost of the state whose hand-image point is ``point``."""
        return cost(self(point), self.config.threshold, self.config.step_cost)

    def member(self, i: int) -> SuccessPredictor:
        """The ensemble's i-th net alone, as a one-net predictor (sharing its weights)."""
        i = validate.count(i, "i", high=len(self.models) - 1)
        one = SuccessPredictor(
            dataclasses.replace(self.config, ensemble=1, seed=self.config.seed + i), self.heights
        )
        one.models = [self.models[i]]
        return one

    def arrays(self) -> dict[str, np.ndarray]:
        """The predictor as plain named arrays (its weights, config and heights as JSON), for
        ``course_lib.course.workbook.save_arrays``; :func:`from_arrays` reads them back."""
        meta = {"config": self.config.__dict__, "heights": self.heights}
        weights = {
            f"w{i}_{k}": v.numpy()
            for i, m in enumerate(self.models)
            for k, v in m.state_dict().items()
        }
        return {"predictor_json": np.array(json.dumps(meta)), **weights}

    def save(self, path: str | Path, metadata: dict | None = None) -> Path:
        """Weights and metadata as ``.npz`` (plain arrays, loadable without pickle)."""
        meta = {"config": self.config.__dict__, "heights": self.heights, **(metadata or {})}
        weights = {
            f"w{i}_{k}": v.numpy()
            for i, m in enumerate(self.models)
            for k, v in m.state_dict().items()
        }
        return artifacts.save_npz(path, weights, meta)


def load_predictor(path: str | Path) -> SuccessPredictor:
    """A predictor saved by :meth:`SuccessPredictor.save`; ``.metadata`` holds what was saved.

    :class:`~course_lib.core.artifacts.ArtifactError` naming the file for anything else (a policy
    file, a truncated file, NaN or missing weights)."""
    import torch

    with artifacts.open_npz(path, "success predictor", ["metadata"]) as f:
        meta = artifacts.metadata(f, ["config"])
        if not isinstance(meta["config"], dict):
            raise artifacts.ArtifactError(
                f"its metadata's config is not a dict: {meta['config']!r}"
            )
        pred = SuccessPredictor(SuccessConfig(**meta["config"]))
        for i, model in enumerate(pred.models):
            head = f"w{i}_"
            state = {
                k[len(head) :]: torch.as_tensor(artifacts.array(f, k))
                for k in f.files
                if k.startswith(head)
            }
            model.load_state_dict(state)
    heights = meta.get("heights")
    pred.heights = None if heights is None else tuple(heights)
    pred.metadata = meta
    return pred


def from_arrays(arrays: dict[str, np.ndarray]) -> SuccessPredictor:
    """A predictor from :meth:`SuccessPredictor.arrays`' arrays; ValueError naming what is
    missing or malformed."""
    import torch

    if "predictor_json" not in arrays:
        raise ValueError("arrays hold no predictor_json: not a predictor's arrays")
    meta = json.loads(str(arrays["predictor_json"]))
    pred = SuccessPredictor(SuccessConfig(**meta["config"]))
    for i, model in enumerate(pred.models):
        head = f"w{i}_"
        state = {
            k[len(head) :]: torch.as_tensor(np.asarray(v))
            for k, v in arrays.items()
            if k.startswith(head)
        }
        try:
            model.load_state_dict(state)
        except RuntimeError as e:
            raise ValueError(
                f"the arrays' weights of net {i} do not fit a 2-{pred.config.hidden}-1 net: {e}"
            ) from e
        if not all(torch.isfinite(v).all() for v in state.values()):
            raise ValueError(f"the arrays' weights of net {i} are not finite")
    heights = meta.get("heights")
    pred.heights = None if heights is None else tuple(heights)
    return pred


def fit_checked(
    config: SuccessConfig,
    collect: Callable[[int, Callable | None], GraspTests],
    heights: tuple[float, float] | None = None,
) -> tuple[SuccessPredictor, GraspTests, np.ndarray]:
    """σ from ``config.samples`` uniform tests, then ``config.checks`` tests of its claims.

    ``collect(n, accept)`` makes n grasp tests, keeping only poses whose hand point p has
    ``accept(p)`` true (None: every pose). With ``config.checks`` > 0, the first fit's σ picks
    where the extra tests go (σ ≥ ``config.check_level``) and σ is fitted again, from the same
    initial weights, on all tests (ours; LR §VI-B fit once). Why: a controller acting on σ stops
    at the first state with σ ≥ θ, i.e. on the edge of the region σ claims, where uniform tests
    are thinnest and one net's extrapolation decides; testing where σ claims success labels
    that edge. ``heights``: σ's height gate (:func:`is_goal`). Returns (σ, all tests used, the
    last fit's loss curve).
    """
    tests = collect(config.samples, None)
    predictor = SuccessPredictor(config, heights)
    history = predictor.fit(tests.points, tests.success)
    if config.checks:
        first = predictor
        extra = collect(config.checks, lambda p: first(p) >= config.check_level)
        tests = tests.extend(extra)
        predictor = SuccessPredictor(config, heights)
        history = predictor.fit(tests.points, tests.success)
    return predictor, tests, history


# ---------------------------------------------------------------- measuring a predictor


def precision_recall(sigma: ArrayLike, success: ArrayLike, threshold: float) -> tuple:
    """(precision, recall) of the rule σ ≥ θ against observed outcomes.

    Precision: of the points predicted successful, the fraction that really succeeded (NaN if
    none is predicted); recall: of the real successes, the fraction predicted (NaN if none).
    """
    s, y = _sigma(sigma), _labels(success, "success")
    if len(s) != len(y):
        raise ValueError(f"sigma has {len(s)} values, success {len(y)}")
    validate.real(threshold, "threshold", low=0.0, high=1.0, open_low=True)
    hit = s >= threshold
    precision = float(np.mean(y[hit])) if hit.any() else float("nan")
    recall = float(np.mean(hit[y])) if y.any() else float("nan")
    return precision, recall


def _sigma(sigma: ArrayLike) -> np.ndarray:
    s = validate.array(sigma, "sigma").reshape(-1)
    if np.any((s < 0) | (s > 1)):
        raise ValueError("sigma must hold success probabilities in [0, 1]")
    return s


def _labels(value: ArrayLike, name: str) -> np.ndarray:
    """Outcomes as a flat bool array: bools or 0/1 (a 0.5 or a NaN is no outcome)."""
    a = np.asarray(value)
    if a.dtype.kind != "b":
        a = validate.array(value, name)
        if not np.isin(a, (0.0, 1.0)).all():
            raise ValueError(f"{name} must hold outcomes (True/False or 0/1), got {value!r}"[:200])
    return a.astype(bool).reshape(-1)


def accuracy(sigma: ArrayLike, success: ArrayLike, cut: float = 0.5) -> float:
    """Fraction of outcomes the rule σ ≥ ``cut`` gets right."""
    s, y = _sigma(sigma), _labels(success, "success")
    if len(s) != len(y):
        raise ValueError(f"sigma has {len(s)} values, success {len(y)}")
    validate.real(cut, "cut", low=0.0, high=1.0)
    return float(np.mean((s >= cut) == y))


def success_map(predictor: Callable[[np.ndarray], np.ndarray], n: int = 81) -> tuple:
    """σ on an n × n grid over the normalised hand image (LR Fig. 3): (ι_x axis, ι_y axis, σ)."""
    axis = np.linspace(-1.0, 1.0, validate.count(n, "n", low=2))
    gx, gy = np.meshgrid(axis, axis)
    sigma = np.asarray(predictor(np.column_stack([gx.ravel(), gy.ravel()]))).reshape(n, n)
    return axis, axis, sigma


# ---------------------------------------------------------------- grasp tests in the cell


@dataclass
class GraspTests:
    """Real grasp tests: where the bowl appeared in the hand image and whether the grasp held."""

    points: np.ndarray  # (n, 2) (ι_x^H, ι_y^H) before the test
    success: np.ndarray  # (n,) bool
    tool: np.ndarray  # (n, 3) tool position at the start (area frame, m)
    bowl: np.ndarray  # (n, 2) bowl position (area frame, m)
    lift: np.ndarray  # (n,) m the bowl rose
    sim_time: float = 0.0  # simulated seconds the tests took

    def __post_init__(self) -> None:
        self.points = validate.array(self.points, "points", (None, 2))
        self.success = _labels(self.success, "success")
        n = len(self.points)
        self.tool = validate.array(self.tool, "tool", (n, 3))
        self.bowl = validate.array(self.bowl, "bowl", (n, 2))
        self.lift = validate.array(self.lift, "lift", (n,))
        if len(self.success) != n:
            raise ValueError(f"success has {len(self.success)} outcomes for {n} points")
        self.sim_time = validate.real(self.sim_time, "sim_time", low=0.0)

    def __len__(self) -> int:
        return len(self.success)

    def arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """The tests as named arrays (for ``np.savez``)."""
        names = ("points", "success", "tool", "bowl", "lift", "sim_time")
        return {prefix + k: np.asarray(getattr(self, k)) for k in names}

    def extend(self, other: GraspTests) -> GraspTests:
        """These tests followed by ``other``'s."""
        names = ("points", "success", "tool", "bowl", "lift")
        arrays = {k: np.concatenate([getattr(self, k), getattr(other, k)]) for k in names}
        return GraspTests(**arrays, sim_time=self.sim_time + other.sim_time)

    @classmethod
    def from_arrays(cls, f: Any, prefix: str = "") -> GraspTests:
        arrays = {k: f[prefix + k] for k in ("points", "success", "tool", "bowl", "lift")}
        sim_time = float(f[prefix + "sim_time"]) if prefix + "sim_time" in f.files else 0.0
        return cls(**arrays, sim_time=sim_time)


def save_grasp_tests(path: str | Path, train: GraspTests, held: GraspTests, metadata: dict):
    """Training and held-out grasp tests in one ``.npz`` with JSON metadata."""
    return artifacts.save_npz(path, {**train.arrays("train_"), **held.arrays("held_")}, metadata)


def load_grasp_tests(path: str | Path) -> tuple[GraspTests, GraspTests, dict]:
    """(training tests, held-out tests, metadata) saved by :func:`save_grasp_tests`."""
    names = ("points", "success", "tool", "bowl", "lift")
    keys = ["metadata", *(p + k for p in ("train_", "held_") for k in names)]
    with artifacts.open_npz(path, "grasp-test set", keys) as f:
        train, held = GraspTests.from_arrays(f, "train_"), GraspTests.from_arrays(f, "held_")
        meta = artifacts.metadata(f)
    train.success, held.success = train.success.astype(bool), held.success.astype(bool)
    return train, held, meta


def collect_grasp_tests(
    cell: Cell,
    n: int,
    rng: np.random.Generator,
    window: Sequence[float] = (0.15, 0.12),
    heights: tuple[float, float] = (0.05, 0.15),
    progress: Callable | None = None,
    accept: Callable[[np.ndarray], bool] | None = None,
) -> GraspTests:
    """``n`` real grasp tests spread over the hand camera's view (LR §VI-B's 189 pairs).

    Each test puts the tool at a uniform offset within ±``window`` (m, x and y) of the bowl at a
    uniform height in ``heights`` (m), and the bowl at a uniform x on the long side such that
    the tool stays in the working area; poses where the bowl is not visible are drawn again
    (they give no point). Uniform offsets cover the image up to its borders; physics decides
    each label. With ``accept``, poses whose hand point p has ``accept(p)`` false are drawn
    again too (RuntimeError after 1000 draws per test asked for).
    """
    n = validate.count(n, "n", low=1)
    if accept is not None:
        validate.function(accept, "accept", "hand point (2,) -> bool")
    window = validate.reals(window, "window", 2, low=0.0)
    lo_h, hi_h = validate.reals(heights, "heights", 2, low=0.0, open_low=True)
    if not lo_h <= hi_h:
        raise ValueError(f"heights must be (low, high) with low ≤ high, got {heights}")
    cfg = cell.config
    lo, hi = cfg.area_low, cfg.area_high
    rows: list[tuple] = []
    sim_time = 0.0
    bar = progress(total=n, desc="grasp tests") if progress else None
    for _ in range(1000 * n):
        if len(rows) == n:
            break
        offset = rng.uniform(-np.asarray(window), np.asarray(window))
        x_lo = max(-cfg.bowl_range, lo[0] - offset[0])
        x_hi = min(cfg.bowl_range, hi[0] - offset[0])
        bowl = np.array([rng.uniform(x_lo, x_hi), 0.0])
        tool = np.array([*(bowl + offset), rng.uniform(*heights)])
        if not (lo[1] <= tool[1] <= hi[1]):
            continue
        obs = cell.reset(tool_xyz=tool, bowl_xy=bowl)
        if obs.hand is None or (accept is not None and not accept(obs.hand)):
            continue
        outcome = cell.grasp_test()
        sim_time += outcome.duration
        rows.append((obs.hand, outcome.success, np.array(obs.tool, float), bowl, outcome.lift))
        if bar is not None:
            bar.update()
    if bar is not None:
        bar.close()
    if len(rows) < n:
        raise RuntimeError(f"found only {len(rows)} of {n} grasp poses in {1000 * n} draws")
    p, s, t, b, lift = (np.array(col) for col in zip(*rows, strict=True))
    return GraspTests(p, s.astype(bool), t, b, lift, sim_time)
