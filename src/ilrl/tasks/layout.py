"""What each feature of a task's state means to the learner: :class:`StateLayout`.

A state is a flat vector of features in two groups:

- **continuous** features (positions, sizes, angles) are measured by the
  state kernel's lengthscales: nearby values mean similar situations;
- **context** features name a *task class* with a few discrete values (how
  many boxes, which one is highlighted): states of different classes need
  different sequences, and ilrl's extensions keep their evidence per class.

A layout may also name the **local** primitives: those whose outcome depends
on the continuous features in ways a success elsewhere does not show (a push
that slides a box along the table works where its straight path is clear of
the obstacle, and collides a few centimetres away). The outcome model holds a
sequence with a local step at its shortest lengthscale and largest noise,
so its successes speak only for states close to several of them (docs: the
method page, "The evidence").

An env declares its layout as the attribute ``state_layout``; the learner
reads it through ``env.get_wrapper_attr("state_layout")``, so a Gymnasium
wrapper may declare its own (:func:`~ilrl.tasks.contract.env_attribute`).
Every setting of the learner is expressed per group (a scale for the
continuous group; the outcome model's lengthscale over it), so no setting names a feature index.

Example:
    >>> layout = StateLayout(continuous=(0, 1, 2, 3), context=(4, 5))
    >>> layout.size, layout.factors(continuous=0.5)
    (6, (0.5, 0.5, 0.5, 0.5, 1.0, 1.0))
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ilrl.tasks.contract import env_attribute, env_name

__all__ = ["StateLayout", "state_layout_of"]


def _indices(name: str, value: Any) -> tuple[int, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise TypeError(f"StateLayout.{name} must be a sequence of feature indices, got {value!r}")
    out = []
    for i in value:
        if isinstance(i, bool) or not isinstance(i, int):
            raise TypeError(f"StateLayout.{name} must hold integer indices, got {i!r}")
        out.append(int(i))
    return tuple(out)


@dataclass(frozen=True)
class StateLayout:
    """The continuous and context groups of a state's features.

    Args:
        continuous: Indices of the features the state kernel measures.
        context: Indices of the features that name a task class.
        names: One name per feature, in index order (``None``: ``state_0``,
            ``state_1``, ...); used for the columns of ``episodes.csv``.
        local: Names of the primitives whose successes speak only for the
            states near them (see the module docs); ``()`` for none.

    Raises:
        TypeError: If an index is not an int, a name not a str, or ``local``
            not a sequence of primitive names.
        ValueError: If the groups overlap, repeat an index, or do not cover
            ``0 .. size - 1`` exactly; or the names do not fit.
    """

    continuous: tuple[int, ...]
    context: tuple[int, ...] = ()
    names: tuple[str, ...] | None = None
    local: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if isinstance(self.local, (str, bytes)) or not isinstance(self.local, Sequence):
            raise TypeError(
                f"StateLayout.local must be a sequence of primitive names, got {self.local!r}"
            )
        if not all(isinstance(n, str) and n for n in self.local):
            raise TypeError(
                f"StateLayout.local must hold non-empty primitive names, got {self.local!r}"
            )
        object.__setattr__(self, "local", tuple(self.local))
        continuous = _indices("continuous", self.continuous)
        context = _indices("context", self.context)
        object.__setattr__(self, "continuous", continuous)
        object.__setattr__(self, "context", context)
        every = continuous + context
        if not every:
            raise ValueError("a StateLayout needs at least one feature")
        problems = []
        for name, group in (("continuous", continuous), ("context", context)):
            repeated = sorted({i for i in group if group.count(i) > 1})
            if repeated:
                problems.append(f"{name} repeats {repeated}")
        both = sorted(set(continuous) & set(context))
        if both:
            problems.append(f"features {both} are both continuous and context")
        size = len(set(every))
        outside = sorted(i for i in set(every) if not 0 <= i < size)
        if outside:
            missing = sorted(set(range(size)) - set(every))
            problems.append(
                f"the groups must cover features 0..{size - 1} exactly, but name {outside} "
                f"and miss {missing}"
            )
        if problems:
            raise ValueError(
                "invalid StateLayout(continuous="
                f"{continuous}, context={context}): " + "; ".join(problems)
            )
        if self.names is not None:
            names = tuple(self.names) if not isinstance(self.names, str) else (self.names,)
            if len(names) != size or not all(isinstance(n, str) and n for n in names):
                raise ValueError(
                    f"StateLayout.names must be {size} non-empty strings, one per feature, "
                    f"got {self.names!r}"
                )
            if len(set(names)) != size:
                raise ValueError(f"StateLayout.names must be distinct, got {names}")
            object.__setattr__(self, "names", names)

    @property
    def size(self) -> int:
        """The number of features of a state."""
        return len(self.continuous) + len(self.context)

    @property
    def feature_names(self) -> tuple[str, ...]:
        """The features' names: ``names``, or ``state_0``, ``state_1``, ..."""
        return (
            self.names if self.names is not None else tuple(f"state_{i}" for i in range(self.size))
        )

    def factors(self, continuous: float, context: float = 1.0) -> tuple[float, ...]:
        """Per-feature factors: ``continuous`` on the continuous group, ``context`` on the other."""
        out = [float(context)] * self.size
        for i in self.continuous:
            out[i] = float(continuous)
        return tuple(out)

    def check_size(self, size: int, *, what: str = "the env's observation") -> None:
        """Raise a :class:`ValueError` unless the layout describes ``size`` features."""
        if size != self.size:
            raise ValueError(
                f"the state layout describes {self.size} features but {what} has {size}; "
                f"declare one index per feature in state_layout"
            )


_HOW = (
    "declare it on the env, e.g. `self.state_layout = StateLayout(continuous=(0, 1), "
    "context=(2,))` in __init__ (from ilrl.tasks import StateLayout): continuous features "
    "are measured by the state kernel, context features name a task class"
)


def state_layout_of(env: Any) -> StateLayout:
    """The :class:`StateLayout` an env declares as ``state_layout`` (wrappers included).

    Raises:
        TypeError: If the env declares none, or something else; the message
            shows how to declare one.
    """
    layout = env_attribute(env, "state_layout")
    if layout is None:
        raise TypeError(
            f"{env_name(env)} declares no state_layout, which ilrl's recommended settings "
            f"need; {_HOW}. (LearnerSettings.paper(), the paper's method as written, runs "
            f"without one.)"
        )
    if not isinstance(layout, StateLayout):
        raise TypeError(
            f"{env_name(env)}.state_layout must be a StateLayout, got {layout!r}; {_HOW}"
        )
    return layout
