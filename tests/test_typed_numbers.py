"""No measured figure is typed into the course text.

A measured number typed into a markdown cell goes stale when its run is regenerated, so the
chapters print such numbers from the computed or loaded results instead (`display(Markdown(...))`
or `print`). This test reads every markdown cell of `solutions/` and fails on a *figure* that no
exemption covers.

A figure is a decimal number (0.37), a number or a range with a unit (13 cm, 8–12 cm, 98 %, 25°),
a multiplier (1.6 times, twenty-fold), a count "k of n", a number in words with a unit ("two
degrees", "forty per cent"), any number after a word of approximation ("about 30", "roughly
two", "≈ 115", "~0.4"), or a number after ≈ or \\sim in LaTeX ($\\approx 0.37$; ≈ 0 and ≈ 1 state
limits, not measurements). It is exempt when it is
1. inside LaTeX math (but for ≈ and \\sim) or inline code, which state equations, definitions,
   bounds and parameters;
2. directly after a relation (=, ≤, ≥, <, >; ≈ is not one), a definition such as θ = 0.95;
3. quoted from a paper: within `CITED` characters before it, in its sentence, the source is named
   (WH, LR, the paper, Table, Fig., §, an author), as in "LR Table I: 0.8006" or "WH's 0.37 px";
4. a protocol constant of its chapter in `CONSTANTS`: a dimension, period, limit or setting of a
   cell or a protocol, fixed by the scene files and the configs, not measured; or a closed form
   worked by hand;
5. a chapter's estimate of its study time.
"""

from __future__ import annotations

import re

import nbformat
import pytest

from course_lib.core import paths

UNIT = r"(?:px|cm/s|rad/s|cm|mm|m/s|m|ms|s|°|%|rad|kg|deg)"
NUMBER = r"[−-]?\d+(?:\.\d+)?"
SPAN = rf"{NUMBER}(?:\s?[–×]\s?±?{NUMBER})*"  # a range 8–12 or a size 35 × 20 × 20
WORDS = r"(?:two|three|four|five|six|ten|twenty|fifty|hundred)"
FIGURE = re.compile(
    rf"(?<![\w.§±/])±?(?:{SPAN}\s?(?:times\b|-fold\b|{UNIT}(?![\w/]))|{WORDS}-fold\b"
    rf"|\d+ (?:of|out of) \d+\b|{NUMBER}\.\d+|\d*\.\d+(?![\w.]))"
)
NUMBER_WORD = (
    r"(?:two|three|four|five|six|seven|eight|nine|ten|eleven|twelve|fifteen|twenty|thirty|forty"
    r"|fifty|sixty|seventy|eighty|ninety|hundred|thousand|a dozen|half a)"
)
UNIT_WORD = (
    r"(?:degrees?(?! of freedom)|centimet(?:re|er)s?|millimet(?:re|er)s?|met(?:re|er)s?|pixels?"
    r"|per ?cent|seconds?|minutes?|hours?)"
)
WORD_FIGURE = re.compile(rf"\b{NUMBER_WORD}(?:[ -]{NUMBER_WORD})?\s+{UNIT_WORD}\b", re.I)
APPROX_WORD = r"(?:about|roughly|around|nearly|near|almost|approximately|some)"
APPROX = re.compile(
    rf"(?:\b{APPROX_WORD}\s+|~\s?|≈\s?)"
    rf"(?:{SPAN}(?:\s?{UNIT}(?![\w/]))?|{NUMBER_WORD}\b|one\b)(?!\s+(?:fixed\s+)?ax[ie]s)",
    re.I,
)
MATH_APPROX = re.compile(rf"(?:\\approx|\\sim|≈)\s*({NUMBER})")
STUDY_TIME = re.compile(r"Study time", re.I)
MASK = re.compile(r"```.*?```|\$\$.*?\$\$|\$[^$\n]+\$|`[^`\n]+`", re.S)
RELATION = re.compile(r"(?:[=≤≥<>]|\\le|\\ge)\s*$")
SOURCE = re.compile(
    r"\b(?:WH|LR|WH's|LR's|paper|paper's|papers|Table [IV]+|Fig\.|Riedmiller|Braun|Craig|Zhou"
    r"|human operator|human's)(?!\w)|§"
)
CITED = 50
SENTENCE_END = re.compile(r"[.;!?](?=\s)|\n\s*\n|\n\s*[*-] ")

AREA = "the working area and its travel limits (LR §III; lr.cell.JacoConfig)"
HEIGHTS = "the heights the grasp tests start from (lr.success)"
CONSTANTS: dict[str, dict[str, str]] = {
    "00": {
        "0.12 kg": "the bowl's mass (sims/jaco_scene.xml)",
        "4 mm": "the bowl's wall (sims/jaco_scene.xml)",
        "15°": "LR §III's hand-camera skew, 'more than 15°'",
        "±15 cm": "the bowl positions' range along the long side (LR §VI-C)",
        "15 cm/s": "move_to's speed limit (lr.cell.JacoConfig)",
        "35 × 20 × 20 cm": AREA,
        "0–3 cm": "the WH cell's range finders (wh.cell.WHCellConfig)",
    },
    "01": {
        "90°": "WH's stated range of motion (quoted)",
        "−90°": "a chart's bound (quoted)",
        "≈0.5": "closed form: the quaternion chart's Lipschitz constant, 2 sin(α/4)/α → 1/2",
        "≈115": "closed form: a jump J = 2 over 1° (0.01745 rad)",
        "≈360": "closed form: a jump J = 2π over 1°",
    },
    "02": {
        "6 px": "the 1-D world's sensor noise (reproduce.mapping)",
        "10 px": "where the distorted mapping's bump sits (reproduce.mapping)",
    },
    "04": {
        "160×120 px": "the stereo cameras' resolution (wh.cell.WHCellConfig)",
        "15 mm": "the plate's distance at the reference pose (sims)",
        "0.5°": "WH §III's rotation cap; the finite-difference step",
        "0.5 mm": "the finite-difference step",
        "0.8 mm": "WH §III's translation cap",
        "±25 mm": "the training box (wh.experiment.WHConfig)",
        "±7 mm": "the training box (wh.experiment.WHConfig)",
        "0.1°": "the retraining's stopping rule (wh.experiment)",
        "0.1 mm": "the retraining's stopping rule (wh.experiment)",
        "2°": "the new goal pose",
        "−1.5°": "the new goal pose",
        "2.5°": "the new goal pose",
        "3 mm": "the new goal pose",
        "−2 mm": "the new goal pose",
        "4 mm": "the new goal pose",
        "10 %": "the injected focal-length error",
        "3°": "an injected hand-eye error",
        "10°": "an injected hand-eye error",
    },
    "05": {"8–12 cm": HEIGHTS},
    "06": {
        "8–12 cm": HEIGHTS,
        "−0.15": "the 1-D toy's actions (lr.toy_reach)",
        "0.15": "the 1-D toy's actions (lr.toy_reach)",
        "35 × 20 cm": AREA,
        "10 s": "the training episodes' 100 steps of 100 ms (NFQConfig.max_steps)",
        "±15 cm": "the bowl displacements of LR's policy selection (LR §VI-C)",
        "10 %": "SB3's DQN anneals ε over 10 % of the budget (lr.dqn_baseline.DQNConfig)",
        "about 100": "closed form: Q < 1 holds at most 1/0.01 steps of cost 0.01",
    },
    "07": {
        "8 cm": "the tool offset of Figure 1's scene",
        "±0.9": "the activation limit (LR §IV-A)",
        "30 × 16 cm": "Figure 2's grid",
        "4 cm": "Figure 2's grid step",
        "80 px": "the table camera's width (lr.cell.JacoConfig)",
        "60 px": "the table camera's height (lr.cell.JacoConfig)",
        "30 × 20 cm": "the bowl's range swept by the collection (LRCConfig.area)",
        "±15 cm": "the bowl's range in x (LRCConfig.area)",
        "±8 cm": "Figure 6's grid in y",
        "30 cm": "the bowl's range in x (LRCConfig.area)",
        "14 cm": "the training strip |τ_x| ≤ 7 cm",
        "35 × 20 cm": AREA,
        "35 cm": AREA,
        "15°": "LR §III's hand-camera skew, 'more than 15°'",
        "1.2": "the plotted value of a bowl out of view (lr_probes)",
    },
    "08": {
        "30 cm": "the bowl's range in x (LRCConfig.area)",
        "±5 cm": "the combined run's bowl range across the area",
        "2 s": "the stall rule (lr.combined.CombinedConfig)",
        "20 s": "an attempt's time limit (lr.combined.CombinedConfig)",
        "1 cm": "the LRC's arrival rule being discussed",
        "95 %": "the confidence level of the Wilson intervals",
        "35 × 20 cm": AREA,
        "2.1 cm/s": "the turntable's speed in LR §VIII-A",
        "3.5°": "LR §VIII-B's camera-error limit",
        "0–15°": "the injected table-camera errors",
    },
}
# everywhere: the control period, the cost, θ, the activation limit, the cells' lengths
COMMON = {
    "100 ms": "the control period of both cells (LR §III)",
    "0.1 s": "the control period",
    "0.01": "the cost of a step outside the goal (LR §VI-A)",
    "0.95": "the threshold θ on σ (LR §VI-A)",
    "0.9": "the activation limit (LR §IV-A)",
    "10 cm": "the LRC's height, the grasp test's lift, the turntable's radius (LR §VII, §VIII-A)",
    "5 cm": "the travel margin past the area's ends; the grasp test's success rise",
    "5 mm": "one action's step per axis; the grasp map's grid",
    "15 cm": "the spacing of LR's bowl positions (LR §VI-C)",
    "0.5 s": "the grasp test's hold",
    "1 s": "the grasp test's closing time",
    "13 cm": "the bowl's diameter (sims/jaco_scene.xml)",
}


def _math_figures(markdown: str) -> list[tuple[int, str]]:
    """(position, "≈ N") for each number after ≈ or \\sim inside LaTeX math, but ≈ 0 and ≈ 1."""
    found = []
    for span in MASK.finditer(markdown):
        if span.group().startswith("`"):
            continue
        for m in MATH_APPROX.finditer(span.group()):
            if float(m[1].replace("−", "-")) not in (0.0, 1.0):
                found.append((span.start(), f"≈ {m[1]}"))
    return found


def figures(markdown: str, constants: dict[str, str] = COMMON) -> list[str]:
    """The figures in a markdown cell that no exemption covers."""
    text = MASK.sub(lambda m: " " * len(m.group()), markdown)
    matches = [(m.start(), m.group()) for m in FIGURE.finditer(text)]
    matches += [(m.start(), m.group()) for m in WORD_FIGURE.finditer(text)]
    matches += [(m.start(), m.group()) for m in APPROX.finditer(text)]
    matches += _math_figures(markdown)
    found, seen = [], set()
    for start, figure in sorted(matches):
        before = text[:start]
        sentence = SENTENCE_END.split(before)[-1]
        if (
            RELATION.search(before)
            or SOURCE.search(sentence[-CITED:])
            or STUDY_TIME.search(sentence)
        ):
            continue
        core = re.sub(rf"^{APPROX_WORD}\s+|^[~≈]\s?", "", figure, flags=re.I)
        if figure in constants or core in constants or figure.replace("≈ ", "≈") in constants:
            continue
        if core in ("0", "1"):
            continue  # ≈ 0, near 1: a limit, not a measurement
        if any(start < s + len(f) and s < start + len(figure) for s, f in seen):
            continue  # one figure matched twice ("about 13 cm" and "13 cm")
        seen.add((start, figure))
        found.append(figure)
    return found


def test_a_typed_measurement_is_found():
    cell = "After 50 steps the image error was 0.37 px, and 98 % of the runs converged."
    assert figures(cell) == ["0.37 px", "98 %"]
    many = "a pixel covers 1.6 times more, twenty-fold past the border, 3 of 10 policies, 8–12 cm"
    assert figures(many) == ["1.6 times", "twenty-fold", "3 of 10", "8–12 cm"]


def test_figures_in_words_in_latex_and_approximate_are_found():
    assert figures("the error stays under about two degrees") == ["about two"]
    assert figures("it drifted forty per cent, roughly 30 policies") == [
        "forty per cent", "roughly 30",
    ]  # fmt: skip
    assert figures("a gain of $\\approx 0.37$ and ~12 steps, near 2 throughout") == [
        "≈ 0.37", "~12", "near 2",
    ]  # fmt: skip
    assert figures("the quotient $\\sim 115$ for a flip") == ["≈ 115"]


def test_words_limits_and_study_times_are_not_figures():
    assert figures("a frame turns about one fixed axis, or about eight axes") == []
    assert figures("at most three degrees of freedom; $s_i \\approx 0$ and $k \\approx 1$") == []
    assert figures("the gain stays near 1; a bump near 10 px", {"10 px": "a setting"}) == []
    assert figures("**Study time:** about three hours, one sitting") == []
    assert figures("a gain of $\\approx 115$", {"≈115": "a closed form"}) == []


def test_definitions_citations_and_constants_are_not_figures():
    assert figures("θ = 0.95 and a step of $\\rho = 0.5$ in `NFQConfig(epsilon=0.2)`") == []
    assert figures("WH Table II: 0.37 px after the servo; LR's distances reach 0.80.") == []
    assert figures("every 100 ms the controller moves the tool 5 mm") == []
    assert figures("LR's peak is 0.80. Ours is 0.28.") == ["0.28"]
    assert figures("the heights 8–12 cm", {"8–12 cm": "the tests"}) == []


def _markdown_figures(notebook) -> dict[int, list[str]]:
    constants = COMMON | CONSTANTS.get(notebook.name[:2], {})
    nb = nbformat.read(notebook, as_version=4)
    typed = {
        i: figures(cell.source, constants)
        for i, cell in enumerate(nb.cells)
        if cell.cell_type == "markdown"
    }
    return {i: f for i, f in typed.items() if f}


def test_a_notebook_with_a_typed_figure_fails(tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("The LRC's worst distance was 0.28, at 12 cm.")]
    nbformat.write(nb, tmp_path / "07_x.ipynb")
    assert _markdown_figures(tmp_path / "07_x.ipynb") == {0: ["0.28", "12 cm"]}


@pytest.mark.parametrize(
    "notebook", sorted(paths.solutions().glob("*.ipynb")), ids=lambda p: p.stem
)
def test_no_measured_figure_in_markdown(notebook):
    typed = _markdown_figures(notebook)
    assert not typed, f"measured figures typed into markdown (cell: figures): {typed}"
