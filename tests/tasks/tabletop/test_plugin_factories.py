"""The plugin's factories: each teacher kind built with the request's parts, and its refusals."""

from __future__ import annotations

import io

import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)

from ilrl.tasks.base import TeacherRequest
from ilrl.tasks.tabletop import plugin
from ilrl.tasks.tabletop.console import TabletopView
from ilrl.tasks.tabletop.teachers import ScriptedTeacher, TerminalTeacher


class _Table:
    def __init__(self, max_boxes):
        self.max_boxes = max_boxes


def test_scripted_and_terminal_teachers_get_the_requests_parts(library):
    scripted = plugin.make_teacher(TeacherRequest("scripted", None, library, seed=7))
    assert type(scripted) is ScriptedTeacher
    assert scripted.library is library and scripted.seed == 7
    answers, shown = io.StringIO("yes\n"), io.StringIO()
    terminal = plugin.make_teacher(
        TeacherRequest("terminal", None, library, seed=5, input=answers, output=shown)
    )
    assert type(terminal) is TerminalTeacher
    assert terminal.input is answers and terminal.output is shown and terminal.seed == 5
    assert terminal.view.library is library and terminal.view.seed == 5


@pytest.mark.parametrize("kind", ["scripted", "terminal"])
def test_options_are_refused_by_the_kinds_that_take_none(library, kind):
    request = TeacherRequest(kind, None, library, seed=0, options={"port": 1, "host": "x"})
    with pytest.raises(ValueError) as info:
        plugin.make_teacher(request)
    assert str(info.value) == (
        f"the {kind} teacher takes no options (host, port); --host and --port are for --teacher web"
    )


def test_an_unknown_kind_is_refused_by_name(library):
    with pytest.raises(ValueError) as info:
        plugin.make_teacher(TeacherRequest("robot", None, library, seed=0))
    assert str(info.value) == ("the tabletop has no 'robot' teacher; use scripted, terminal or web")


def test_the_web_teacher_listens_where_asked_with_the_tabletops_view(library, tmp_path):
    pytest.importorskip("ilrl.web")
    shown = io.StringIO()
    address = tmp_path / "console.json"
    history = ("episode",)
    with pytest.raises(ValueError) as info:
        plugin.make_teacher(
            TeacherRequest("web", None, library, seed=0, options={"port": 0, "colour": 1})
        )
    assert str(info.value) == "the web teacher takes host and port, not colour"
    teacher = plugin.make_teacher(
        TeacherRequest(
            "web",
            None,
            library,
            seed=3,
            output=shown,
            options={"host": "127.0.0.1", "port": 0},
            history=history,
            address=address,
        )
    )
    try:
        assert type(teacher.view) is TabletopView
        assert teacher.view.library is library and teacher.view.seed == 3
        assert teacher.output is shown
        assert teacher.episodes == ["episode"]
        assert teacher.server.port > 0
        assert address.exists()  # the console's port and token were kept there
    finally:
        teacher.close()


def test_make_view_passes_segmenter_and_seed(library):
    view = plugin.make_view(library, 9)
    assert type(view) is TabletopView and view.library is library and view.seed == 9
    default = plugin.make_view()
    assert default.seed == 0


def test_longest_plan_counts_the_split():
    # 3 boxes: grasp, displace to storage, grasp, carry, grasp, displace, retract.
    assert plugin.longest_plan(_Table(3)) == 7
    assert plugin.longest_plan(_Table(2)) == 3
    assert plugin.longest_plan(_Table(1)) == 3


def test_figures_and_policy_map_are_the_tabletops():
    from ilrl.tasks.tabletop.figures import FIGURES

    figures = plugin.figures()
    assert figures == dict(FIGURES) and figures is not FIGURES
    # The positional and keyword arguments reach the tabletop's own checks.
    with pytest.raises(ValueError, match=r"got 1$"):
        plugin.policy_map(None, _Table(3), [], None, [1], grid=1)
    with pytest.raises(ValueError, match="1 to 2 boxes in this run, got 3"):
        plugin.policy_map(None, _Table(2), [], None, [1], n_boxes=3)


def _own_library():
    from ilrl.tasks.tabletop import PrimitiveLibrary

    return PrimitiveLibrary.default().replace(tempo=2.0)  # not the shared default


def _free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_each_factory_passes_its_own_library_not_the_default():
    own = _own_library()
    assert plugin.make_view(own, 2).library is own
    terminal = plugin.make_teacher(TeacherRequest("terminal", None, own, seed=1))
    assert terminal.library is own and terminal.view.library is own


def test_the_web_teacher_gets_the_env_library_and_port_asked_for():
    pytest.importorskip("ilrl.web")
    from types import SimpleNamespace

    from ilrl.tasks.tabletop.synthetic import SymbolicTabletop

    own, env, port = _own_library(), SymbolicTabletop(seed=0), _free_port()
    with pytest.raises(ValueError) as info:
        plugin.make_teacher(
            TeacherRequest("web", env, own, seed=0, options={"size": 1, "port": 0, "colour": 2})
        )
    assert str(info.value) == "the web teacher takes host and port, not colour, size"
    # A request without an address (any object with the request's other fields)
    # keeps the console's port and token nowhere.
    request = SimpleNamespace(
        kind="web",
        env=env,
        segmenter=own,
        seed=6,
        output=io.StringIO(),
        history=(),
        options={"host": "127.0.0.1", "port": port},
    )
    teacher = plugin.make_teacher(request)
    try:
        assert teacher.env is env
        assert teacher.view.library is own and teacher.view.seed == 6
        assert teacher.server.port == port
    finally:
        teacher.close()
