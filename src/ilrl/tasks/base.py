"""What a task plugin bundles: :class:`Task` and its :class:`Experiment` s.

A task plugin gives ilrl everything it needs to run a task family, and
nothing in ilrl's core knows its names:

- its experiments (names, default episode counts, ``[env]`` overrides);
- an env factory from its ``[env]`` table, with that table's schema (a
  pydantic model in strict mode, see :class:`~ilrl.experiments.config.Table`);
- a scripted teacher (and any other teacher kinds it supports);
- a segmenter, which turns a demonstration's trajectory into a sequence;
- optionally its figures and its policy map.

A plugin is a :class:`Task` instance, announced in the ``ilrl.tasks``
entry-point group of its package's metadata::

    [project.entry-points."ilrl.tasks"]
    sorting = "ilrl_sorting:TASK"

so that ``pip install`` adds ``ilrl run <its experiment>`` and ``ilrl tasks``
lists it (see :mod:`ilrl.tasks.registry`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import IO, Any

__all__ = ["Experiment", "Task", "TeacherRequest"]


@dataclass(frozen=True)
class Experiment:
    """A named experiment of a task: its episode count and its ``[env]`` settings.

    Attributes:
        name: The name ``ilrl run`` takes, unique among the installed tasks.
        episodes: Episodes a run has by default.
        env: Overrides of the ``[env]`` table's defaults.
        description: One line for ``ilrl tasks``.
    """

    name: str
    episodes: int
    env: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or self.name != self.name.strip():
            raise ValueError(f"an experiment needs a non-empty name, got {self.name!r}")
        e = self.episodes
        if isinstance(e, bool) or not isinstance(e, int) or e < 1:
            raise ValueError(f"experiment {self.name!r}: episodes must be an integer >= 1")


@dataclass(frozen=True)
class TeacherRequest:
    """What a task's teacher factory is given.

    Attributes:
        kind: The teacher kind, one of the task's ``teachers``.
        env: The env the teacher will teach in.
        segmenter: The task's segmenter (a teacher that reads trajectory files uses it).
        seed: The run's seed, for the teacher's own randomness.
        input: Where a person's answers come from (a terminal teacher).
        output: Where a person is shown the questions.
        options: The teacher kind's own settings from the command line (the
            web teacher's ``host`` and ``port``).
        history: The run's episodes committed so far (a resumed run's), for
            a teacher that shows them.
        address: Where a web teacher keeps its console's port and token (the
            run's ``console.json``; ``None``: nowhere), so that a resumed run's
            console is at the URL of the one before and its open page reconnects.
    """

    kind: str
    env: Any
    segmenter: Any
    seed: int
    input: IO[str] | None = None
    output: IO[str] | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    history: tuple[Any, ...] = ()
    address: Any = None


@dataclass(frozen=True)
class Task:
    """A task family, as a plugin (see the module docs).

    Attributes:
        name: The task's name, e.g. ``"tabletop"``.
        description: One line for ``ilrl tasks``.
        experiments: Its experiments.
        env_table: The ``[env]`` table's schema: a
            :class:`~ilrl.experiments.config.Table` subclass whose fields have
            defaults and ranges.
        make_env: Builds the env from a validated ``[env]`` table and the
            longest sequence the learner considers (``max_length``), plus
            keyword arguments of the env (e.g. ``render_mode``).
        make_teacher: Builds a teacher from a :class:`TeacherRequest`.
        make_segmenter: Builds the segmenter.
        teachers: The teacher kinds ``make_teacher`` knows; the first is
            the default of ``ilrl run``. Every task is also taught from the
            browser (``web``, see :attr:`teacher_kinds`) without listing it
            here: with its ``view``, or the generic one.
        figures: Returns the task's figure writers by file name (called when a
            run draws its figures, so that importing the plugin stays cheap):
            each takes the run's episodes and its ``[env]`` table and returns
            a matplotlib figure.
        longest_plan: The most steps a correct sequence of this task can need
            under an ``[env]`` table, so a ``max_length`` below it is refused
            at start (``None``: not known).
        random_workspace: A seeded generator of workspaces: given a seed (an
            integer >= 0) and the experiment's ``[env]`` table, the ``[env]``
            keys of a random valid workspace (``ilrl sweep --workspaces``;
            ``None``: the task has none).
        view: Builds the task's :class:`~ilrl.teaching.TeachingView` (what a
            person teaching it sees: the scene, the vocabulary's meanings, dry
            runs) from the segmenter (``None``: the task's default) and a
            seed; ``None``: the console uses
            :class:`~ilrl.web.view.GenericView`, built from the task contract.
        policy_map: Draws what a run's learner would do over states of the
            task's choosing (``ilrl policy-map``; the tabletop's is the
            paper's Fig. 3), called as ``policy_map(env, env_table, episodes,
            new_learner, stages, **options)`` with the run's env, ``[env]``
            table and episodes, a factory of learners with the run's settings
            (each rebuilt by replaying episodes), the stages (numbers of
            episodes) and the command's options; it returns an object with
            ``to_dict()`` and ``figure(env_table)``, and raises
            ``ValueError`` for options it refuses. ``None``: the task has none.
    """

    name: str
    description: str
    experiments: tuple[Experiment, ...]
    env_table: type
    make_env: Callable[..., Any]
    make_teacher: Callable[[TeacherRequest], Any]
    make_segmenter: Callable[[], Any]
    teachers: tuple[str, ...] = ("scripted",)
    figures: Callable[[], Mapping[str, Callable[..., Any]]] | None = None
    longest_plan: Callable[[Any], int] | None = None
    random_workspace: Callable[[int, Any], Mapping[str, Any]] | None = None
    view: Callable[[Any, int], Any] | None = None
    policy_map: Callable[..., Any] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"a task needs a non-empty name, got {self.name!r}")
        if not self.experiments:
            raise ValueError(f"task {self.name!r} has no experiments")
        names = [e.name for e in self.experiments]
        if len(set(names)) != len(names):
            raise ValueError(f"task {self.name!r} names an experiment twice: {names}")
        if not self.teachers:
            raise ValueError(f"task {self.name!r} has no teacher kinds")
        for part in ("make_env", "make_teacher", "make_segmenter"):
            if not callable(getattr(self, part)):
                raise TypeError(f"task {self.name!r}: {part} must be callable")

    @property
    def teacher_kinds(self) -> tuple[str, ...]:
        """Every teacher kind ``ilrl run --teacher`` takes: ``teachers``, and ``web`` always."""
        return self.teachers if "web" in self.teachers else (*self.teachers, "web")

    def experiment(self, name: str) -> Experiment:
        """The experiment of that name.

        Raises:
            KeyError: If the task has none.
        """
        for experiment in self.experiments:
            if experiment.name == name:
                return experiment
        raise KeyError(name)
