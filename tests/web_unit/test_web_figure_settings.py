"""The figure's marks keep their sizes whatever the person's matplotlib settings say.

The page shows the figure at its own size: a ``matplotlibrc`` with bigger
default markers must not blow the failure marks up over the bars.
"""

from __future__ import annotations

import matplotlib
from test_web_figure import RUN

from ilrl.web.figure import decisions_figure


def test_the_marks_keep_their_sizes_under_other_defaults():
    with matplotlib.rc_context({"lines.markersize": 15, "lines.linewidth": 5}):
        fig = decisions_figure(RUN)
    top, bottom = fig.axes
    (marks,) = top.get_lines()
    assert marks.get_markersize() == 6
    assert [line.get_markersize() for line in bottom.get_lines()] == [4, 4]
    assert [line.get_linewidth() for line in bottom.get_lines()] == [2, 2]
