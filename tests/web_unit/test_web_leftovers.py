"""What the console leaves behind and what it takes from the person's settings.

An upload is read from a temporary folder of its own, never from the
folder the run was started in, and its answer's time is kept; the figure
is a 500 x 340 PNG whatever the person's matplotlib settings say of saved
figures.
"""

from __future__ import annotations

import base64
import os

import pytest

sorting = pytest.importorskip("ilrl_sorting")

from test_web_teacher_jobs import LIFT, TASK, WAIT  # noqa: E402
from test_web_teacher_jobs import ask as ask  # noqa: E402  (the fixture)

from ilrl.actions import ActionSequence  # noqa: E402


def test_an_upload_leaves_nothing_in_the_runs_folder(ask, tmp_path, monkeypatch):
    from ilrl.demonstrations import Demonstration, save_demonstration

    a = ask("demonstrate")
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    trajectory = env.simulate(ActionSequence.parse(LIFT))["trajectory"]
    saved = save_demonstration(tmp_path / "d.npz", Demonstration(trajectory, None, {}))
    data = base64.b64encode(saved.read_bytes()).decode()
    here = tmp_path / "run"
    here.mkdir()
    monkeypatch.chdir(here)
    reply = a.run(a.teacher.job_upload(a.q["id"], "d.npz", data, None, None))
    assert reply == {"ok": True, "summary": f"trajectory d.npz, read as {LIFT}"}
    assert os.listdir(here) == []
    # The answer's time is kept, in seconds since the question was asked.
    (waited,) = a.teacher.timings["answer"]
    assert 0 <= waited < WAIT


def test_the_figure_is_a_png_of_its_own_size_whatever_the_settings(tmp_path):
    import imageio.v3 as iio
    import matplotlib

    from ilrl.web.figure import decisions_png

    settings = {"savefig.format": "svg", "savefig.dpi": 40, "figure.dpi": 72}
    with matplotlib.rc_context(settings):
        data = decisions_png([])
    assert data.startswith(b"\x89PNG")
    assert iio.imread(data, extension=".png").shape[:2] == (340, 500)
