"""The exercises' checks, one module per chapter (``ch01``, ``ch02``, ...).

Each module registers its checks with :func:`course_lib.course.grading.exercise`; importing
:func:`load_all` makes every chapter's checks available to the test suite.
"""

import importlib
import pkgutil

from course_lib.course.grading import EXERCISES


def load_all() -> dict:
    for info in pkgutil.iter_modules(__path__):
        importlib.import_module(f"{__name__}.{info.name}")
    return EXERCISES
