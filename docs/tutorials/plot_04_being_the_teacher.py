"""
Being the teacher yourself
==========================

:class:`~ilrl.tasks.tabletop.TerminalTeacher` puts a person in the scripted
teacher's place: it shows the task and the robot's proposal in the terminal,
reads whether you approve, and takes a demonstration either as a typed
sequence or as a recorded trajectory file, which the HMM library segments.

Here its input is a string, so the tutorial runs unattended; at a terminal
you would run ``ilrl run single-box --teacher terminal`` and type the same.
"""

# %%
# A task and the teacher
# ----------------------
import io
import tempfile
from pathlib import Path

from ilrl.tasks.tabletop import PrimitiveLibrary, ScriptedTeacher, TabletopStackEnv, TerminalTeacher

env = TabletopStackEnv(max_boxes=1)
env.reset(seed=3)
library = PrimitiveLibrary.default()

# %%
# Typing a demonstration
# ----------------------
# A sequence is written as ``primitive:reference`` steps. A mistyped step is
# answered with what is wrong and a second prompt. Below is everything the
# teacher printed: the task and its map, the prompt, the answer to the
# mistyped ``lift:target_0`` and the second prompt. The typed lines themselves
# do not appear, since here they come from a string and not a keyboard.
answers = io.StringIO("grasp:start_0 lift:target_0\ngrasp:start_0 displace:target_0 retract:rest\n")
shown = io.StringIO()
teacher = TerminalTeacher(input=answers, output=shown, library=library, picture="text")
demo = teacher.demonstrate(env)
print(shown.getvalue())
print("demonstrated:", demo.intended)

# %%
# Judging a proposal
# ------------------
# ``y`` approves, ``n`` rejects; anything else is asked again.
teacher = TerminalTeacher(
    input=io.StringIO("maybe\ny\n"), output=io.StringIO(), library=library, picture="text"
)
proposal = env.action_sequence_space.parse("grasp:start_0 displace:target_0 retract:rest")
print("approved:", teacher.judge(env, proposal))

# %%
# Demonstrating with a recorded trajectory
# ----------------------------------------
# A trajectory file (NPZ, see :mod:`ilrl.demonstrations.trajectory`) holds time
# stamps, hand positions, the gripper state and the reference points. Here the
# scripted teacher records one; a motion-capture pipeline would write the same
# format. Typing the file's path instead of a sequence makes the terminal
# teacher segment it.
recorded = ScriptedTeacher(library, seed=0).demonstrate(env)
path = Path(tempfile.mkdtemp()) / "demo.npz"
recorded.save(path)
teacher = TerminalTeacher(
    input=io.StringIO(f"{path}\n"), output=io.StringIO(), library=library, picture="text"
)
from_file = teacher.demonstrate(env)
print("recorded:", recorded.intended)
print("segmented from the file:", library.segment(from_file.trajectory))
env.close()
