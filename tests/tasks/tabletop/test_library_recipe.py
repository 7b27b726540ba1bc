"""A small library trained by the default recipe reads new demonstrations back.

:meth:`PrimitiveLibrary.build_default` with 8 tasks (two of each stack kind,
one robot-style execution in four) is enough to segment the scripted
teacher's demonstrations of tasks it never saw; its duration models say that
longer paths take longer, as motions do.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher, SymbolicTabletop


def test_a_small_default_library_segments_new_demonstrations_back():
    lib = PrimitiveLibrary.build_default(seed=1, n_tasks=8)
    assert lib.primitives == ("grasp", "displace", "push", "retract")
    assert all(m.n_states == 8 for m in lib.models.values())
    assert lib.penalty == 100.0
    for model in lib.models.values():
        _, slope, std = model.duration
        assert slope > 0 and std >= 0
        assert np.all(model.occupancy > 0)
    teacher = ScriptedTeacher(seed=5)
    for i in range(12):
        env = SymbolicTabletop(seed=777 + i)
        env.reset(n_boxes=1 + i % 3, box_index=0 if i % 2 == 0 else None)
        demo = teacher.demonstrate(env)
        assert lib.segment(demo.trajectory) == demo.intended, i
