"""Chapter 05 checks: the grasp-success predictor and the cost it defines (LR §IV-B, §VI-A,B).

Every case is a small array whose answer follows from the definitions by hand.
"""

from __future__ import annotations

import numpy as np
import torch

from course_lib.course import grading
from course_lib.course.grading import Case
from course_lib.lr import success

CHAPTER = "05"

# ---------------------------------------------------------------- 1. the cost c(s')


def reference_cost(sigma, threshold, step_cost):
    """LR §VI-A: 0 where σ ≥ θ, else the step cost (elementwise, numpy array out)."""
    return np.asarray(success.cost(sigma, threshold, step_cost))


def _cost_cases() -> list[Case]:
    sig = np.array([0.0, 0.5, 0.94, 0.95, 0.951, 1.0])
    return [
        Case((sig, 0.95, 0.01), np.array([0.01, 0.01, 0.01, 0.0, 0.0, 0.0]), "θ = 0.95"),
        Case((sig, 0.5, 0.01), np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]), "θ = 0.5 (exactly σ)"),
        Case((sig, 0.99, 0.02), np.array([0.02] * 5 + [0.0]), "θ = 0.99, cost 0.02"),
        *_drawn_costs(),
    ]


def _drawn_costs() -> list[Case]:
    rng = grading.case_rng(51)
    cases = []
    for k in range(2):
        theta, step_cost = float(rng.uniform(0.3, 0.99)), float(rng.uniform(0.001, 0.1))
        sig = np.r_[rng.uniform(0, 1, 7), theta]  # one state exactly at θ
        expected = np.where(sig >= theta, 0.0, step_cost)
        cases.append(Case((sig, theta, step_cost), expected, f"drawn θ and cost ({k + 1})"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_cost,
    forbid=("course_lib.lr.success.cost",),
    wrong=[
        lambda: lambda s, t, c: np.where(np.asarray(s) > t, 0.0, c),  # σ = θ is not a success
        lambda: lambda s, t, c: np.where(np.asarray(s) >= t, c, 0.0),  # costs swapped
        lambda: lambda s, t, c: np.where(np.asarray(s) >= 0.95, 0.0, c),  # θ ignored
        lambda: lambda s, t, c: c * (1 - np.asarray(s)),  # a graded cost, not LR's
    ],
)
def check_cost(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(sigma, threshold, step_cost)`` → c(s') per state (LR §VI-A)."""
    return grading.check_function("cost", answer, _cost_cases(), grading.close(), quiet=quiet)


# ---------------------------------------------------------------- 2. precision and recall at θ


def reference_precision_recall(sigma, grasped, threshold):
    """(precision, recall) of "σ ≥ θ predicts a successful grasp"."""
    return success.precision_recall(sigma, grasped, threshold)


def _pr_cases() -> list[Case]:
    sig = np.array([0.99, 0.97, 0.95, 0.96, 0.5, 0.2, 0.1, 0.99])
    real = np.array([True, True, False, False, True, False, False, True])
    return [
        Case((sig, real, 0.95), (3 / 5, 3 / 4), "θ = 0.95"),
        Case((sig, real, 0.98), (1.0, 2 / 4), "θ = 0.98"),
        Case((sig, real, 0.4), (4 / 6, 4 / 4), "θ = 0.4"),
        Case((sig[:3], real[:3], 0.96), (1.0, 1.0), "three tests"),
        *_drawn_tests(),
    ]


def _drawn_tests() -> list[Case]:
    """Drawn grasp tests: precision = successes among σ ≥ θ, recall = σ ≥ θ among successes."""
    rng = grading.case_rng(52)
    cases = []
    for k in range(2):
        sig = rng.uniform(0, 1, 60)
        real = rng.uniform(0, 1, 60) < sig
        theta = float(rng.uniform(0.3, 0.8))
        hit = sig >= theta
        expected = (float(real[hit].mean()), float(hit[real].mean()))
        cases.append(Case((sig, real, theta), expected, f"60 drawn tests ({k + 1})"))
    return cases


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_precision_recall,
    forbid=("course_lib.lr.success.precision_recall",),
    wrong=[
        lambda: lambda s, y, t: reference_precision_recall(s, y, t)[::-1],  # swapped
        lambda: lambda s, y, t: reference_precision_recall(np.asarray(s) - 1e-12, y, t),  # >
        lambda: lambda s, y, t: (success.accuracy(s, y, t), reference_precision_recall(s, y, t)[1]),
    ],
)
def check_precision_recall(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(sigma, grasped, threshold)`` → (precision, recall)."""
    return grading.check_function(
        "precision_recall", answer, _pr_cases(), grading.close(), quiet=quiet
    )


# ---------------------------------------------------------------- 3. choosing θ


def reference_lowest_safe_threshold(sigma, grasped, thetas, target):
    """The lowest θ of ``thetas`` whose precision is at least ``target`` (NaN if none)."""
    for theta in sorted(thetas):
        precision, _ = success.precision_recall(sigma, grasped, theta)
        if np.isfinite(precision) and precision >= target:
            return float(theta)
    return float("nan")


def _highest_safe(sigma, grasped, thetas, target):
    ok = [t for t in thetas if success.precision_recall(sigma, grasped, t)[0] >= target]
    return float(max(ok)) if ok else float("nan")


def _theta_cases() -> list[Case]:
    rng = grading.case_rng(5)
    sig = rng.uniform(0, 1, 400)
    real = rng.uniform(0, 1, 400) < sig**3  # success grows likelier with σ
    thetas = [0.5, 0.7, 0.8, 0.9, 0.95, 0.99]
    cases = []
    for target in (0.6, 0.8, 0.9):
        expected = reference_lowest_safe_threshold(sig, real, thetas, target)
        cases.append(Case((sig, real, thetas, target), expected, f"target precision {target}"))
    cases.append(Case((sig, real, thetas, 1.01), float("nan"), "an impossible target"))
    return cases


def _same_or_both_nan(received, expected) -> bool:
    try:
        r, e = float(received), float(expected)
    except (TypeError, ValueError):
        return False
    return (np.isnan(r) and np.isnan(e)) or r == e


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_lowest_safe_threshold,
    wrong=[
        lambda: _highest_safe,  # the most cautious θ, not the one with the most reach
        lambda: lambda s, y, ts, p: float(min(ts)),  # ignores the target
        lambda: lambda s, y, ts, p: success.precision_recall(s, y, min(ts))[0],  # a precision
    ],
)
def check_lowest_safe_threshold(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(sigma, grasped, thetas, target)`` → the lowest θ reaching the target precision."""
    return grading.check_function(
        "lowest_safe_threshold",
        answer,
        _theta_cases(),
        _same_or_both_nan,
        show_inputs=False,
        quiet=quiet,
    )


# ---------------------------------------------------------------- 4. one Rprop step


def reference_rprop_step(params, grad, prev_grad, step, etas, step_sizes):
    """One step of Rprop as ``torch.optim.Rprop`` does it (iRprop−, Riedmiller & Braun 1993):
    per weight, grow the step by η+ while the gradient keeps its sign, shrink it by η− and skip
    the move (remember a zero gradient) when the sign flips; clip to [Δmin, Δmax]; move by
    −step·sign(g). Returns (new params, gradient to remember, new step)."""
    w, g = np.asarray(params, float), np.asarray(grad, float).copy()
    prev, step = np.asarray(prev_grad, float), np.asarray(step, float)
    minus, plus = etas
    low, high = step_sizes
    same = g * prev
    step = np.where(same > 0, np.minimum(step * plus, high), step)
    step = np.where(same < 0, np.maximum(step * minus, low), step)
    g[same < 0] = 0.0
    return w - step * np.sign(g), g, step


def _torch_rprop_path(x0, a, b, lr, etas, step_sizes, n):
    """``n`` steps of torch.optim.Rprop on f(x) = Σ a_i (x_i − b_i)² (float64): the path of x."""
    x = torch.tensor(np.asarray(x0, float), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.Rprop([x], lr=lr, etas=etas, step_sizes=step_sizes)
    path = []
    for _ in range(n):
        opt.zero_grad()
        (torch.as_tensor(a) * (x - torch.as_tensor(b)) ** 2).sum().backward()
        opt.step()
        path.append(x.detach().numpy().copy())
    return np.array(path)


def _student_rprop_path(answer, x0, a, b, lr, etas, step_sizes, n):
    """The same path with the student's step: prev_grad starts at 0, step at Δ0 (as torch)."""
    x = np.asarray(x0, float)
    prev, step = np.zeros_like(x), np.full_like(x, lr)
    path = []
    for _ in range(n):
        grad = 2 * np.asarray(a) * (x - np.asarray(b))
        x, prev, step = (
            np.asarray(v, float) for v in answer(x, grad, prev, step, etas, step_sizes)
        )
        path.append(x.copy())
    return np.array(path)


def _rprop_cases() -> list[Case]:
    ones = np.ones(4)
    by_hand = (
        ones,
        np.array([2.0, -3.0, 0.0, 0.5]),  # same sign, flipped sign, zero, same sign
        np.array([1.0, 1.0, 1.0, 1.0]),
        np.array([0.1, 0.1, 0.1, 45.0]),
        (0.5, 1.2),
        (1e-6, 50.0),
    )
    expected = (
        np.array([1 - 0.12, 1.0, 1.0, 1 - 50.0]),
        np.array([2.0, 0.0, 0.0, 0.5]),
        np.array([0.12, 0.05, 0.1, 50.0]),
    )
    floor = (ones, -ones, ones, np.full(4, 1.5e-6), (0.5, 1.2), (1e-6, 50.0))
    floor_expected = (ones, np.zeros(4), np.full(4, 1e-6))
    cases = [
        Case(by_hand, expected, "by hand: grow, flip, zero, Δmax"),
        Case(floor, floor_expected, "sign flips at a tiny step: Δmin"),
    ]
    rng = grading.case_rng(8)
    a, b, x0 = rng.uniform(0.5, 2, 5), rng.uniform(-1, 1, 5), rng.uniform(-2, 2, 5)
    for lr, etas, sizes, n in [
        (0.1, (0.5, 1.2), (1e-6, 50.0), 40),
        (0.5, (0.3, 1.5), (1e-3, 1.0), 25),
    ]:
        path = _torch_rprop_path(x0, a, b, lr, etas, sizes, n)
        cases.append(
            Case(("path", x0, a, b, lr, etas, sizes, n), path, f"{n} steps vs torch.optim.Rprop")
        )
    return cases


def _rprop_wrong(no_skip=False, magnitude=False, swapped=False, no_clip=False, ascend=False):
    def step_fn(params, grad, prev_grad, step, etas, step_sizes):
        w, g = np.asarray(params, float), np.asarray(grad, float).copy()
        prev, st = np.asarray(prev_grad, float), np.asarray(step, float)
        minus, plus = etas[::-1] if swapped else etas
        low, high = (0.0, np.inf) if no_clip else step_sizes
        same = g * prev
        st = np.where(same > 0, np.minimum(st * plus, high), st)
        st = np.where(same < 0, np.maximum(st * minus, low), st)
        if not no_skip:
            g[same < 0] = 0.0
        move = st * (g if magnitude else np.sign(g))
        return (w + move) if ascend else (w - move), g, st

    return step_fn


@grading.exercise(
    CHAPTER,
    reference=lambda: reference_rprop_step,
    forbid=("torch.optim.Rprop.step", "torch.optim.rprop.rprop"),
    wrong=[
        lambda: _rprop_wrong(no_skip=True),  # moves after a sign flip (Rprop+ without backtrack)
        lambda: _rprop_wrong(magnitude=True),  # step × gradient: Rprop uses only its sign
        lambda: _rprop_wrong(swapped=True),  # η+ and η− exchanged
        lambda: _rprop_wrong(no_clip=True),  # no Δmin / Δmax
        lambda: _rprop_wrong(ascend=True),  # climbs the error
    ],
)
def check_rprop_step(answer, quiet: bool = False) -> grading.CheckResult:
    """``answer(params, grad, prev_grad, step, etas, step_sizes)`` → (params, prev_grad, step)."""

    def run(*args):
        if args and isinstance(args[0], str):  # a path case: iterate the step on a quadratic
            return _student_rprop_path(answer, *args[1:])
        return answer(*args)

    return grading.check_function(
        "rprop_step",
        answer if not callable(answer) else run,
        _rprop_cases(),
        show_inputs=False,
        quiet=quiet,
    )
