"""An upload's base64 is read strictly: a character outside its alphabet is damage.

A lenient decoder would drop the stray character and read a file that did
not arrive as it was sent.
"""

from __future__ import annotations

import base64

import pytest

sorting = pytest.importorskip("ilrl_sorting")

from test_web_teacher_jobs import LIFT, TASK  # noqa: E402
from test_web_teacher_jobs import ask as ask  # noqa: E402  (the fixture)

from ilrl.actions import ActionSequence  # noqa: E402


def test_a_stray_character_in_the_base64_is_refused(ask, tmp_path):
    from ilrl.demonstrations import Demonstration, save_demonstration
    from ilrl.web.refusal import Refused

    a = ask("demonstrate")
    env = sorting.SortingEnv()
    env.reset(seed=0, options=TASK)
    trajectory = env.simulate(ActionSequence.parse(LIFT))["trajectory"]
    saved = save_demonstration(tmp_path / "d.npz", Demonstration(trajectory, None, {}))
    data = base64.b64encode(saved.read_bytes()).decode()
    stray = data[:100] + "*" + data[100:]
    with pytest.raises(Refused) as caught:
        a.run(a.teacher.job_upload(a.q["id"], "d.npz", stray, None, None))
    assert str(caught.value) == "d.npz: the upload is damaged; choose the file again"
    reply = a.run(a.teacher.job_upload(a.q["id"], "d.npz", data, None, None))
    assert reply["ok"] is True
