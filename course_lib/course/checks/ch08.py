"""Checks for Chapter 08: the combined system, pursuit and robustness (LR §VIII)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from course_lib.course.grading import Case, case_rng, check_function, equal, exercise
from course_lib.lr import combined

CHAPTER = "08"


def _euclid_mode(hand, table):
    if hand is not None and np.linalg.norm(hand) <= 0.9:
        return "src"
    return "lrc" if table is not None else "hold"


def _blind_lrc(hand, table):
    if hand is not None and np.max(np.abs(hand)) <= 0.9:
        return "src"
    return "lrc"


def _strict(hand, table):
    if hand is not None and np.max(np.abs(hand)) < 0.9:
        return "src"
    return "lrc" if table is not None else "hold"


@exercise(
    CHAPTER,
    reference=lambda: combined.choose_mode,
    wrong=[lambda: _euclid_mode, lambda: _blind_lrc, lambda: _strict],
)
def check_choose_mode(choose_mode, quiet=False):
    """Which controller acts: "src", "lrc" or "hold" (LR §IV-A, Fig. 2)."""
    t = np.array([0.1, 0.2])
    cases = [
        Case((np.array([0.2, -0.3]), t), "src", "well inside the activation area"),
        Case((np.array([0.8, 0.8]), t), "src", "a corner of the area (max norm ≤ 0.9)"),
        Case((np.array([0.9, -0.9]), None), "src", "on the border counts (≤ 0.9)"),
        Case((np.array([0.95, 0.0]), t), "lrc", "seen, but too close to the image border"),
        Case((None, t), "lrc", "only the table camera sees it"),
        Case((np.array([0.95, 0.0]), None), "hold", "near the border and no table point"),
        Case((None, None), "hold", "neither camera sees it: stand still"),
    ]
    rng = case_rng(80)
    for k in range(6):
        hand = rng.uniform(-1.0, 1.0, 2) if k % 3 else None
        table = rng.uniform(-1.0, 1.0, 2) if k % 2 else None
        cases.append(
            Case((hand, table), combined.choose_mode(hand, table), f"drawn points ({k + 1})")
        )
    return check_function("choose_mode", choose_mode, cases, equal, quiet=quiet)


def _turntable(t, radius, omega=0.21, phase=0.0):
    return combined.Turntable(radius, angular_speed=omega, phase=phase).position(t)


def _constant_speed(t, radius, omega=0.21, phase=0.0):
    w = 0.021 / radius if radius > 0 else 0.0  # every radius at 2.1 cm/s: not a turntable
    return radius * np.array([np.cos(w * t + phase), np.sin(w * t + phase)])


def _swapped(t, radius, omega=0.21, phase=0.0):
    a = omega * t + phase
    return radius * np.array([np.sin(a), np.cos(a)])


@exercise(
    CHAPTER,
    reference=lambda: _turntable,
    forbid=("course_lib.lr.combined.Turntable.position",),
    wrong=[lambda: _constant_speed, lambda: _swapped],
)
def check_turntable(turntable, quiet=False):
    """The bowl's (x, y) on a turntable centred at the origin (LR §VIII-A)."""
    cases = [
        Case((0.0, 0.10), np.array([0.10, 0.0]), "t = 0: at angle 0"),
        Case((np.pi / 2 / 0.21, 0.10), np.array([0.0, 0.10]), "a quarter turn later"),
        Case((10.0, 0.05), 0.05 * np.array([np.cos(2.1), np.sin(2.1)]), "r = 5 cm after 10 s"),
        Case((3.0, 0.08, 0.21, 1.0), 0.08 * np.array([np.cos(1.63), np.sin(1.63)]), "with a phase"),
    ]
    rng = case_rng(82)
    for k in range(2):
        t, r, w, p = (
            rng.uniform(0, 60),
            rng.uniform(0.02, 0.1),
            rng.uniform(0.05, 0.5),
            rng.uniform(-3, 3),
        )
        cases.append(Case((t, r, w, p), _turntable(t, r, w, p), f"a drawn turntable ({k + 1})"))
    return check_function("turntable", turntable, cases, quiet=quiet)


def _same_or_nan(received, expected) -> bool:
    try:
        r = float(received)
    except (TypeError, ValueError):
        return False
    return bool(np.isnan(r)) if np.isnan(expected) else bool(np.isclose(r, expected))


def _any_passing(errors, rates, level=0.95):
    ok = np.asarray(errors)[np.asarray(rates) >= level]
    return float(ok.max()) if len(ok) else float("nan")


def _first_failing(errors, rates, level=0.95):
    bad = np.flatnonzero(np.asarray(rates) < level)
    return float(errors[bad[0]]) if len(bad) else float(errors[-1])


@exercise(
    CHAPTER,
    reference=lambda: combined.largest_safe_error,
    wrong=[
        lambda: _any_passing,
        lambda: _first_failing,
        lambda: lambda errors, rates, level=0.95: combined.largest_safe_error(errors, rates),
    ],
)
def check_largest_safe_error(largest_safe_error, quiet=False):
    """The largest error up to which every tested size kept ≥ 95 % success (LR §VIII-B)."""
    e = np.array([0.0, 1.0, 2.0, 3.0, 3.5, 4.0, 5.0])
    cases = [
        Case((e, np.array([1, 1, 1, 0.97, 0.95, 0.80, 0.60])), 3.5, "the paper's answer"),
        Case((e, np.array([1, 1, 0.9, 1, 1, 1, 1])), 1.0, "a dip counts, a recovery does not"),
        Case((e, np.ones(7)), 5.0, "never failed: the largest size tested"),
        Case((e, np.array([0.5, 1, 1, 1, 1, 1, 1])), float("nan"), "fails without any error: nan"),
        Case((e, np.array([1, 1, 0.93, 0.92, 0.85, 0.8, 0.6])), 3.0, "level 0.9", {"level": 0.9}),
        Case((e, np.array([1, 0.9, 0.85, 0.7, 0.75, 0.5, 0.4])), 2.0, "level 0.8", {"level": 0.8}),
        *_drawn_levels(),
    ]
    return check_function(
        "largest_safe_error", largest_safe_error, cases, _same_or_nan, quiet=quiet
    )


def _drawn_levels() -> list[Case]:
    """Drawn error sizes, falling success rates and levels (level is an argument, not 0.95)."""
    rng = case_rng(83)
    cases = []
    for k in range(3):
        e = np.cumsum(rng.uniform(0.2, 1.5, 8))
        rates = np.clip(1.0 - np.cumsum(rng.uniform(0, 0.08, 8)), 0, 1)
        level = float(rng.uniform(0.6, 0.97))
        expected = combined.largest_safe_error(e, rates, level)
        cases.append(
            Case(
                (e, rates), expected, f"drawn sizes ({k + 1}), level {level:.2f}", {"level": level}
            )
        )
    return cases


# ---------------------------------------------------------------- Exercise 4: the hand-over loop

ZONE = np.array([0.4, 0.0])  # the fake's grasp zone in the hand image
HAND_SCALE = 0.10  # m of table per image unit in the fake's hand camera
TABLE_SCALE = 0.20  # m of table per image unit in the fake's table camera
STEP = 0.005  # m per action component and period (the Jaco cell's 5 cm/s × 100 ms)
HOP = 0.015  # m per period of move_to (the Jaco cell's 15 cm/s × 100 ms)


@dataclass(frozen=True)
class FakeObservation:
    hand: np.ndarray | None
    table: np.ndarray | None
    tool: np.ndarray


class FakeCell:
    """A 2-D stand-in for the Jaco cell with the calls of LR's loop and a log of them.

    The hand camera sees the bowl's offset from the tool, scaled to [−1, 1] (beyond that: not
    visible); the table camera sees the bowl's position, scaled. ``jumps`` moves the bowl at
    given frames (a kick), frames in ``table_blind`` have no table point, and ``slippery`` makes
    every grasp test fail.
    """

    def __init__(self, tool, bowl, jumps=None, table_blind=(), slippery=False):
        self.tool, self.bowl = np.array(tool, float), np.array(bowl, float)
        self.jumps, self.table_blind, self.slippery = dict(jumps or {}), set(table_blind), slippery
        self.frame, self.log = 0, []

    def observe(self) -> FakeObservation:
        rel = (self.bowl - self.tool) / HAND_SCALE
        hand = None if np.max(np.abs(rel)) > 1 else rel
        table = None if self.frame in self.table_blind else self.bowl / TABLE_SCALE
        return FakeObservation(hand, table, self.tool.copy())

    def _next(self) -> FakeObservation:
        self.frame += 1
        if self.frame in self.jumps:
            self.bowl = np.array(self.jumps[self.frame], float)
        return self.observe()

    def step(self, action) -> FakeObservation:
        """One SRC period: the tool moves by STEP·action (a ∈ {−1, 0, 1}^3; z is ignored)."""
        a = np.asarray(action)
        if a.shape != (3,) or not np.all(np.isin(a, (-1, 0, 1))):
            raise ValueError(f"action must be in {{-1, 0, 1}}^3, got {action!r}")
        self.tool = self.tool + STEP * a[:2]
        self.log.append(("step", *(int(v) for v in a)))
        return self._next()

    def move_to(self, target) -> FakeObservation:
        """One LRC period: the tool moves up to HOP towards ``target`` (x, y)."""
        d = np.asarray(target, float)[:2] - self.tool
        n = float(np.linalg.norm(d))
        self.tool = self.tool + (d if n <= HOP else d / n * HOP)
        self.log.append(("move_to", *np.round(target, 6)))
        return self._next()

    def grasp_test(self) -> bool:
        self.log.append(("grasp",))
        hand = self.observe().hand
        return not self.slippery and hand is not None and np.max(np.abs(hand - ZONE)) < 0.1


def fake_lrc(table, bias=(0.0, 0.0)):
    """The fake's LRC: the bowl's position read back from the table point, plus a bias."""
    return np.asarray(table) * TABLE_SCALE + np.asarray(bias)


def fake_src(obs: FakeObservation) -> np.ndarray:
    """The fake's SRC: step so that the hand point moves towards the grasp zone."""
    e = obs.hand - ZONE
    a = np.where(np.abs(e) > 0.02, np.sign(e), 0.0)
    return np.array([a[0], a[1], 0], dtype=int)


def fake_should_grasp(obs: FakeObservation) -> bool:
    return obs.hand is not None and bool(np.max(np.abs(obs.hand - ZONE)) <= 0.04)


def hand_over(cell, lrc_target, src_action, should_grasp, max_frames=200, lost_frames=10):
    """One attempt of LR's combined loop (LR §IV-A, Fig. 2), the SRC taking over at once.

    Every frame: SRC inside the activation area (grasp if it decides to, else one SRC step),
    else LRC towards the target of this frame's table point, else hold still; ``lost_frames``
    consecutive frames without the bowl end the attempt. Returns (outcome, modes).
    """
    return _loop(cell, lrc_target, src_action, should_grasp, max_frames, lost_frames, _lr_rule)


def _lr_rule(obs, arrived: bool) -> tuple[str, np.ndarray | None]:
    """LR's hand-over: this frame's controller from this frame's points."""
    return combined.choose_mode(obs.hand, obs.table), obs.table


def _loop(cell, lrc_target, src_action, should_grasp, max_frames, lost_frames, rule):
    """The loop of :func:`hand_over` with each frame's controller and the table point the LRC
    drives to given by ``rule(obs, arrived)`` (``arrived``: the last LRC move reached its
    target); the wrong answers below change only the rule."""
    modes, blind, obs, arrived = [], 0, cell.observe(), True
    for _ in range(max_frames):
        mode, table = rule(obs, arrived)
        modes.append(mode)
        if mode == "src":
            blind = 0
            if obs.hand is not None and should_grasp(obs):
                return ("grasped" if cell.grasp_test() else "grasp_failed"), modes
            obs = cell.step(src_action(obs) if obs.hand is not None else np.zeros(3, dtype=int))
        elif mode == "lrc":
            blind = 0
            target = lrc_target(table)
            obs = cell.move_to(target)
            arrived = bool(np.linalg.norm(obs.tool - target) < 1e-9)
        else:
            obs = cell.step(np.zeros(3, dtype=int))
            blind += 1
            if blind >= lost_frames:
                return "object_lost", modes
    return "timeout", modes


SCENARIOS: dict[str, dict[str, Any]] = {
    "nominal: LRC, then the SRC grasps": dict(tool=(0.12, 0.06), bowl=(-0.05, 0.02)),
    "the bowl is kicked away while the SRC acts": dict(
        tool=(0.12, 0.06), bowl=(-0.05, 0.02), jumps={12: (-0.17, 0.09)}
    ),
    "the table camera misses the first frames": dict(
        tool=(0.12, 0.06), bowl=(-0.05, 0.02), table_blind=range(4)
    ),
    "nobody sees the bowl: give up": dict(
        tool=(0.12, 0.06), bowl=(-0.05, 0.02), table_blind=range(99)
    ),
    "the fingers close but the bowl slips": dict(tool=(0.0, 0.0), bowl=(0.04, 0.0), slippery=True),
    "a biased LRC: take over during the move": dict(
        tool=(0.12, 0.06), bowl=(-0.05, 0.02), bias=(-0.2, 0.0)
    ),
    "out of time": dict(tool=(0.12, 0.06), bowl=(-0.05, 0.02), max_frames=5),
}


def drawn_scenarios() -> dict[str, dict[str, Any]]:
    """Starts, bowls and a kick drawn with ``case_rng`` (fresh ones in the hidden test)."""
    rng = case_rng(84)
    out: dict[str, dict[str, Any]] = {}
    for k in range(2):
        tool, bowl = rng.uniform(-0.15, 0.15, 2), rng.uniform(-0.15, 0.15, 2)
        out[f"a drawn start and bowl ({k + 1})"] = dict(tool=tuple(tool), bowl=tuple(bowl))
    kick = {int(rng.integers(8, 16)): tuple(rng.uniform(-0.18, 0.18, 2))}
    out["a drawn kick"] = dict(tool=(0.12, 0.06), bowl=(-0.05, 0.02), jumps=kick)
    return out


def run_scenario(hand_over_fn, name: str, scenarios: dict | None = None):
    """Run ``hand_over_fn`` on a fresh fake cell of scenario ``name``: (outcome, modes, calls)."""
    s = dict((scenarios or SCENARIOS)[name])
    bias, max_frames = s.pop("bias", (0.0, 0.0)), s.pop("max_frames", 200)
    cell = FakeCell(**s)
    outcome, modes = hand_over_fn(
        cell, lambda t: fake_lrc(t, bias), fake_src, fake_should_grasp, max_frames=max_frames
    )
    return outcome, list(modes), cell.log


def _latched(cell, lrc_target, src_action, should_grasp, max_frames=200, lost_frames=10):
    """Once the SRC is in charge it stays in charge (not reactive)."""
    latched = False

    def rule(obs, arrived: bool) -> tuple[str, np.ndarray | None]:
        nonlocal latched
        mode = "src" if latched else combined.choose_mode(obs.hand, obs.table)
        latched = latched or mode == "src"
        return mode, obs.table

    return _loop(cell, lrc_target, src_action, should_grasp, max_frames, lost_frames, rule)


def _stale_table(cell, lrc_target, src_action, should_grasp, max_frames=200, lost_frames=10):
    """Drives on the last table point when the table camera misses the bowl (drives blind), and
    gives up after the first frame without either point."""
    last = None

    def rule(obs, arrived: bool) -> tuple[str, np.ndarray | None]:
        nonlocal last
        last = obs.table if obs.table is not None else last
        return combined.choose_mode(obs.hand, last), last

    return _loop(cell, lrc_target, src_action, should_grasp, max_frames, 1, rule)


def _settle_first(cell, lrc_target, src_action, should_grasp, max_frames=200, lost_frames=10):
    """Hands over only once the LRC's move has arrived (our refinement, not LR's rule)."""
    last = None

    def rule(obs, arrived: bool) -> tuple[str, np.ndarray | None]:
        nonlocal last
        mode = combined.choose_mode(obs.hand, obs.table)
        if mode == "src" and last == "lrc" and not arrived:
            mode = "lrc" if obs.table is not None else "hold"
        last = mode
        return mode, obs.table

    return _loop(cell, lrc_target, src_action, should_grasp, max_frames, lost_frames, rule)


def _never_gives_up(cell, lrc_target, src_action, should_grasp, max_frames=200, lost_frames=10):
    """Holds still for ever when nobody sees the bowl."""
    return hand_over(cell, lrc_target, src_action, should_grasp, max_frames, lost_frames=10**9)


def _same_run(received, expected) -> bool:
    try:
        outcome, modes, log = received
        return outcome == expected[0] and list(modes) == expected[1] and log == expected[2]
    except (TypeError, ValueError):
        return False


@exercise(
    CHAPTER,
    reference=lambda: hand_over,
    wrong=[lambda: _latched, lambda: _stale_table, lambda: _settle_first, lambda: _never_gives_up],
)
def check_hand_over(hand_over_fn, quiet=False):
    """LR's loop on a fake cell: the outcome, the controller of every frame and every call."""
    every = {**SCENARIOS, **drawn_scenarios()}
    cases = [Case((name,), run_scenario(hand_over, name, every), name) for name in every]
    return check_function(
        "hand_over",
        lambda name: run_scenario(hand_over_fn, name, every),
        cases,
        _same_run,
        show_inputs=False,
        quiet=quiet,
    )


def lrc_spells(modes) -> int:
    """How many separate times the LRC took charge in a run's list of modes."""
    return sum(m == "lrc" and (k == 0 or modes[k - 1] != "lrc") for k, m in enumerate(modes))


KICKED = "the bowl is kicked away while the SRC acts"


@exercise(
    CHAPTER,
    reference=lambda: lambda kicks: kicks + 1,
    wrong=[
        lambda: lambda kicks: 2,  # the prose's one kick, for every count
        lambda: lambda kicks: kicks,  # the first approach forgotten
        lambda: lambda kicks: 2 * kicks + 1,  # a spell per lost and per regained view
    ],
)
def check_predicted_lrc_spells(predicted, quiet=False):
    """Predict, then run: ``predicted(kicks)`` → how often the LRC takes charge when the bowl is
    kicked out of the hand camera's view ``kicks`` times while the SRC acts (LR §IV-A: the LRC
    acts whenever the object is outside the activation area); the one-kick scenario that the
    notebook plays gives the count the hand-over loop really shows."""
    one = lrc_spells(run_scenario(hand_over, KICKED)[1])
    kicks = [1, 0, *(int(k) for k in case_rng(85).integers(2, 6, 2))]
    cases = [Case((k,), one + (k - 1), f"{k} kick{'s' * (k != 1)}") for k in kicks]
    return check_function(
        "predicted_lrc_spells", predicted, cases, equal, show_inputs=False, quiet=quiet
    )
