"""nbgrader settings for this course: copy this file into the nbgrader course folder (where you
run ``nbgrader``), as the README's instructor section shows.

``Execute.timeout`` is the seconds one cell may run in ``nbgrader autograde``: nbgrader's default
of 30 s stops Chapter 06's policy-evaluation cell on a busy 2-core machine. The value is
``course_lib grade``'s own per-cell limit, so both graders stop the same cells.
"""

from course_lib.course.batch_grade import CELL_TIMEOUT

c = get_config()  # noqa: F821 (nbgrader's config loader provides get_config)
c.Execute.timeout = int(CELL_TIMEOUT)
