"""Gymnasium's view of action sequences: :class:`SequenceSpace`.

A task's env takes a whole :class:`~ilrl.actions.ActionSequence` in ``step``;
its ``action_space`` is a :class:`SequenceSpace`, the same sequences as a
``MultiDiscrete`` array, so that Gymnasium's tools (``check_env``, wrappers,
vectorised envs) can sample and check actions. Needs the ``sim`` extra
(gymnasium).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

try:
    from gymnasium import spaces
except ImportError as error:  # pragma: no cover - depends on the installation
    raise ImportError(
        "ilrl.tasks.spaces needs gymnasium, which is missing; install it with "
        "`pip install ilrl[sim]`"
    ) from error

from ilrl.actions import ActionSequence, ActionSpace

__all__ = ["SequenceSpace"]


class SequenceSpace(spaces.MultiDiscrete):
    """Action sequences as a ``MultiDiscrete`` array: ids + 1, 0 pads.

    ``nvec`` is ``[n_primitives + 1] * max_length + [n_references + 1] * max_length``.
    :meth:`sample` draws valid sequences only (a uniform length, then uniform
    steps), so generic Gymnasium tools never produce a malformed action.

    Args:
        action_space: The ilrl vocabulary and maximum length.
        seed: Seed of the sampler.
    """

    def __init__(self, action_space: ActionSpace, seed: int | None = None) -> None:
        self.sequences = action_space
        L = action_space.max_length
        nvec = [len(action_space.primitives) + 1] * L + [len(action_space.references) + 1] * L
        super().__init__(np.asarray(nvec, dtype=np.int64), dtype=np.int64, seed=seed)

    def to_array(self, sequence: ActionSequence) -> np.ndarray:
        """The array form of ``sequence``."""
        encoded = self.sequences.encode(sequence, dtype=torch.float64)[0].numpy()
        return (encoded.astype(np.int64) + 1).astype(self.dtype)

    def to_sequence(self, action: Any) -> ActionSequence:
        """Any accepted action form as a validated sequence.

        Args:
            action: An :class:`~ilrl.actions.ActionSequence`, its text form, or
                the array that :meth:`to_array` gives.

        Raises:
            ValueError: For a sequence or text the action space refuses; for an
                array of a wrong shape, non-integer or out-of-range ids, or
                padding anywhere but after the last step.
        """
        if isinstance(action, ActionSequence):
            return self.sequences.validate(action)
        if isinstance(action, str):
            return self.sequences.parse(action)
        array = np.asarray(action)
        if array.shape != self.shape:
            raise ValueError(
                f"an action must have shape {self.shape} (max_length={self.sequences.max_length} "
                f"primitive ids + 1, then as many reference ids + 1, 0 padding), got {array.shape}"
            )
        if not np.issubdtype(array.dtype, np.integer):
            if not np.all(np.isfinite(array)) or not np.array_equal(array, np.round(array)):
                raise ValueError(f"an action must hold integer ids, got {array.tolist()}")
            array = array.astype(np.int64)
        bad = np.flatnonzero((array < 0) | (array >= self.nvec))
        if bad.size:
            i = int(bad[0])
            part = "primitive" if i < self.sequences.max_length else "reference"
            raise ValueError(
                f"action entry {i} = {int(array[i])} is not a valid {part} id + 1: valid values "
                f"are 1..{int(self.nvec[i]) - 1}, and 0 for padding"
            )
        return self.sequences.decode(torch.as_tensor(array - 1, dtype=torch.float64))[0]

    def sample(self, mask: Any = None, probability: Any = None) -> np.ndarray:
        """A uniformly random valid sequence as an array.

        Gymnasium's ``mask`` and ``probability`` select entries independently,
        which would let padding fall between steps; they are refused.
        """
        if mask is not None or probability is not None:
            raise ValueError(
                "SequenceSpace.sample takes no mask or probability: masking its entries one "
                "by one could put padding between steps; sample without them and keep the "
                "sequences you want"
            )
        L = self.sequences.max_length
        n = int(self.np_random.integers(1, L + 1))
        out = np.zeros(2 * L, dtype=self.dtype)
        out[:n] = self.np_random.integers(1, len(self.sequences.primitives) + 1, size=n)
        out[L : L + n] = self.np_random.integers(1, len(self.sequences.references) + 1, size=n)
        return out

    def __repr__(self) -> str:
        return f"SequenceSpace(max_length={self.sequences.max_length})"
