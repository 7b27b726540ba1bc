r"""Steps, action sequences and the space of action sequences.

A *step* pairs a motion primitive with a reference point; an *action sequence*
is a non-empty, variable-length tuple of steps (:ref:`method-vocabulary`). The
:class:`ActionSpace` fixes the vocabulary of primitives and reference points
and a maximum length, and converts sequences to and from the float tensor
encoding the kernels consume (:ref:`method-kernel-choices`): ``max_length`` primitive ids,
then ``max_length`` reference ids, each id ``>= 0``, right-padded with ``-1``.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np
import torch
from torch import Tensor

__all__ = [
    "PAD",
    "ActionSequence",
    "ActionSpace",
    "Step",
    "unique_codes",
]

#: The padding id of the encoding.
PAD = -1

_SEPARATOR = ":"


@dataclass(frozen=True, order=True)
class Step:
    """One step of an action sequence: a primitive aimed at a reference point.

    Args:
        primitive: The name of the motion primitive, e.g. ``"grasp"``.
        reference: The name of the reference point, e.g. ``"start_0"``.
    """

    primitive: str
    reference: str

    def __post_init__(self) -> None:
        for field, value in (("primitive", self.primitive), ("reference", self.reference)):
            if not isinstance(value, str):
                raise TypeError(f"Step.{field} must be a str, got {type(value).__name__}")
            if not value or _SEPARATOR in value or value != value.strip() or " " in value:
                raise ValueError(
                    f"Step.{field} {value!r} is not a valid name: use a non-empty name "
                    f"without whitespace or {_SEPARATOR!r}"
                )

    @classmethod
    def parse(cls, text: str) -> Step:
        """Parse ``"primitive:reference"``, e.g. ``Step.parse("grasp:start_0")``."""
        parts = text.split(_SEPARATOR)
        if len(parts) != 2 or not parts[0] or not parts[1]:
            raise ValueError(
                f"malformed step {text!r}: write a step as 'primitive{_SEPARATOR}reference', "
                f"a primitive and a reference point of the task"
            )
        return cls(parts[0], parts[1])

    def __str__(self) -> str:
        return f"{self.primitive}{_SEPARATOR}{self.reference}"


class ActionSequence(Sequence[Step]):
    """An immutable, hashable, non-empty sequence of :class:`Step` objects.

    Its text form is the steps' text forms separated by spaces, and
    ``ActionSequence.parse(str(seq)) == seq``.

    Args:
        steps: The steps, in execution order. ``(primitive, reference)`` tuples
            are accepted in place of :class:`Step` objects.

    Example:
        >>> seq = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
        >>> len(seq), seq[0].primitive
        (3, 'grasp')
        >>> str(seq)
        'grasp:start_0 displace:target_0 retract:rest'
    """

    __slots__ = ("_hash", "_steps")
    _steps: tuple[Step, ...]
    _hash: int

    def __init__(self, steps: Iterable[Step | tuple[str, str]]) -> None:
        if isinstance(steps, str):
            raise TypeError(
                "ActionSequence takes an iterable of steps; use ActionSequence.parse(text) "
                "for the text form"
            )
        converted = []
        for step in steps:
            if isinstance(step, Step):
                converted.append(step)
            elif isinstance(step, tuple) and len(step) == 2:
                converted.append(Step(*step))
            else:
                raise TypeError(
                    f"an action sequence holds Step objects or (primitive, reference) "
                    f"tuples, got {step!r}"
                )
        if not converted:
            raise ValueError("an action sequence must hold at least one step, got none")
        object.__setattr__(self, "_steps", tuple(converted))
        object.__setattr__(self, "_hash", hash(self._steps))

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"ActionSequence is immutable; cannot set {name!r}")

    def __delattr__(self, name: str) -> None:
        raise AttributeError(f"ActionSequence is immutable; cannot delete {name!r}")

    @classmethod
    def parse(cls, text: str) -> ActionSequence:
        """Parse the text form ``"grasp:start_0 displace:target_0 retract:rest"``.

        Steps are separated by whitespace; commas are accepted as separators too.
        """
        if not isinstance(text, str):
            raise TypeError(f"ActionSequence.parse takes a str, got {type(text).__name__}")
        tokens = text.replace(",", " ").split()
        if not tokens:
            raise ValueError(
                "an action sequence must hold at least one step, got empty text; write its "
                "steps as primitive:reference, separated by spaces"
            )
        return cls(Step.parse(token) for token in tokens)

    @property
    def steps(self) -> tuple[Step, ...]:
        """The steps as a tuple."""
        return self._steps

    @property
    def primitives(self) -> tuple[str, ...]:
        """The primitive of every step."""
        return tuple(step.primitive for step in self._steps)

    @property
    def references(self) -> tuple[str, ...]:
        """The reference point of every step."""
        return tuple(step.reference for step in self._steps)

    @overload
    def __getitem__(self, index: int) -> Step: ...

    @overload
    def __getitem__(self, index: slice) -> tuple[Step, ...]: ...

    def __getitem__(self, index: int | slice) -> Step | tuple[Step, ...]:
        return self._steps[index]

    def __len__(self) -> int:
        return len(self._steps)

    def __iter__(self) -> Iterator[Step]:
        return iter(self._steps)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        if isinstance(other, ActionSequence):
            return self._steps == other._steps
        return NotImplemented

    def __lt__(self, other: ActionSequence) -> bool:
        return self._steps < other._steps

    def __str__(self) -> str:
        return " ".join(str(step) for step in self._steps)

    def __repr__(self) -> str:
        return f"ActionSequence.parse({str(self)!r})"


class ActionSpace:
    """The vocabulary of primitives and reference points, and a maximum length.

    Args:
        primitives: The primitive names; a primitive's id is its index here.
        references: The reference-point names; a reference's id is its index.
        max_length: The longest admissible sequence (ilrl's default: 12).

    Example:
        >>> space = ActionSpace(["grasp", "retract"], ["start_0", "rest"], max_length=4)
        >>> X = space.encode([ActionSequence.parse("grasp:start_0 retract:rest")])
        >>> X.shape
        torch.Size([1, 8])
        >>> space.decode(X)[0] == ActionSequence.parse("grasp:start_0 retract:rest")
        True
    """

    def __init__(
        self,
        primitives: Sequence[str],
        references: Sequence[str],
        max_length: int = 12,
    ) -> None:
        self.primitives: tuple[str, ...] = self._check_vocabulary("primitives", primitives)
        self.references: tuple[str, ...] = self._check_vocabulary("references", references)
        if isinstance(max_length, bool) or not isinstance(max_length, int) or max_length < 1:
            raise ValueError(f"max_length must be a positive int, got {max_length!r}")
        self.max_length = max_length
        self._primitive_id = {name: i for i, name in enumerate(self.primitives)}
        self._reference_id = {name: i for i, name in enumerate(self.references)}

    @staticmethod
    def _check_vocabulary(name: str, symbols: Sequence[str]) -> tuple[str, ...]:
        if isinstance(symbols, str):
            raise TypeError(f"{name} must be a sequence of names, not one str")
        symbols = tuple(symbols)
        if not symbols:
            raise ValueError(f"{name} must name at least one symbol")
        for symbol in symbols:
            if not isinstance(symbol, str):
                raise TypeError(f"{name} must be str names, got {symbol!r}")
            Step(symbol, "x")  # Step validates the characters a name may hold.
        duplicates = sorted({s for s in symbols if symbols.count(s) > 1})
        if duplicates:
            raise ValueError(f"{name} must be distinct; repeated: {duplicates}")
        return symbols

    # ------------------------------------------------------------------ sizes
    @property
    def dim(self) -> int:
        """The width of the encoding: ``2 * max_length``."""
        return 2 * self.max_length

    @property
    def steps(self) -> tuple[Step, ...]:
        """Every step of the vocabulary, primitive-major."""
        return tuple(Step(p, r) for p in self.primitives for r in self.references)

    # ------------------------------------------------------------- validation
    def validate(self, seq: ActionSequence) -> ActionSequence:
        """Check that ``seq`` uses this space's symbols and fits ``max_length``.

        Returns:
            ``seq`` itself, so the call can be chained.

        Raises:
            ValueError: Naming the offending step and the valid choices.
        """
        if not isinstance(seq, ActionSequence):
            raise TypeError(
                f"expected an ActionSequence, got {type(seq).__name__}; build one with "
                f"ActionSequence.parse(text) or ActionSequence(steps)"
            )
        if len(seq) > self.max_length:
            raise ValueError(
                f"sequence {str(seq)!r} has {len(seq)} steps, more than max_length="
                f"{self.max_length}; shorten it or build the ActionSpace with a larger "
                f"max_length"
            )
        # Counted from 1, as a person counts the steps they typed.
        for position, step in enumerate(seq, start=1):
            if step.primitive not in self._primitive_id:
                raise ValueError(
                    f"step {position} ({step}) has unknown primitive {step.primitive!r}; "
                    f"valid primitives: {list(self.primitives)}"
                )
            if step.reference not in self._reference_id:
                raise ValueError(
                    f"step {position} ({step}) has unknown reference point "
                    f"{step.reference!r}; valid reference points: {list(self.references)}"
                )
        return seq

    def parse(self, text: str) -> ActionSequence:
        """Parse the text form and validate it against this space.

        A malformed text's error ends with an example in this space's own
        vocabulary (its first primitive and reference point).
        """
        try:
            seq = ActionSequence.parse(text)
        except ValueError as exc:
            example = f"{self.primitives[0]}{_SEPARATOR}{self.references[0]}"
            raise ValueError(f"{exc}, e.g. {example!r}") from None
        return self.validate(seq)

    # --------------------------------------------------------------- encoding
    def encode(
        self,
        seqs: ActionSequence | Iterable[ActionSequence],
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> Tensor:
        """Encode sequences as the kernels' float tensor.

        Args:
            seqs: One sequence or an iterable of ``n`` sequences.
            dtype: Floating dtype of the result (ids are exact in float32 too).
            device: Device of the result.

        Returns:
            A ``n x 2*max_length`` tensor: primitive ids, then reference ids,
            right-padded with ``-1``.
        """
        if isinstance(seqs, ActionSequence):
            seqs = [seqs]
        if isinstance(seqs, str):
            raise TypeError("encode takes ActionSequence objects; parse text first")
        seqs = list(seqs)
        L = self.max_length
        rows = []
        for seq in seqs:
            self.validate(seq)
            pad = [PAD] * (L - len(seq))
            rows.append(
                [self._primitive_id[p] for p in seq.primitives]
                + pad
                + [self._reference_id[r] for r in seq.references]
                + pad
            )
        if not rows:
            return torch.empty(0, 2 * L, dtype=dtype, device=device)
        return torch.tensor(rows, dtype=dtype, device=device)

    def holds_primitive(self, codes: Tensor, primitives: Iterable[str]) -> Tensor:
        """Which encoded sequences hold a step of one of ``primitives``.

        Args:
            codes: Encodings, ``... x 2*max_length`` (as :meth:`encode` gives them).
            primitives: Names of primitives of this space.

        Returns:
            A ``...`` bool tensor.

        Raises:
            ValueError: If a name is not a primitive of this space.
        """
        primitives = list(primitives)
        unknown = [p for p in primitives if p not in self._primitive_id]
        if unknown:
            raise ValueError(
                f"primitives {unknown} are not of the action space (its primitives: "
                f"{', '.join(self.primitives)})"
            )
        ids = torch.tensor(
            [self._primitive_id[p] for p in primitives], dtype=codes.dtype, device=codes.device
        )
        return (codes[..., : self.max_length, None] == ids).any(-1).any(-1)

    def decode(self, X: Tensor) -> list[ActionSequence]:
        """Decode an encoding back into sequences: the exact inverse of :meth:`encode`.

        Args:
            X: A ``n x 2*max_length`` (or ``2*max_length``) tensor.

        Raises:
            ValueError: If a row is not a valid encoding, naming the row and why.
        """
        if not isinstance(X, Tensor):
            raise TypeError(f"decode takes a torch.Tensor, got {type(X).__name__}")
        if X.dtype == torch.bool or X.is_complex():
            raise TypeError(
                f"decode takes a real-valued encoding (integer or float), got dtype {X.dtype}"
            )
        if X.dim() == 1:
            X = X.unsqueeze(0)
        if X.dim() != 2 or X.shape[-1] != self.dim:
            raise ValueError(
                f"expected an encoding of shape n x {self.dim} (2 * max_length), got "
                f"{tuple(X.shape)}"
            )
        values = X.detach().to("cpu", torch.float64)
        if not torch.isfinite(values).all():
            bad = int((~torch.isfinite(values)).any(-1).nonzero()[0])
            raise ValueError(f"row {bad} of the encoding holds a non-finite value")
        rounded = values.round()
        if not torch.equal(rounded, values):
            bad = int((rounded != values).any(-1).nonzero()[0])
            raise ValueError(
                f"row {bad} of the encoding holds non-integer ids: {values[bad].tolist()}"
            )
        ids = rounded.long().tolist()
        L = self.max_length
        return [self._decode_row(i, row[:L], row[L:]) for i, row in enumerate(ids)]

    def _decode_row(self, i: int, prims: list[int], refs: list[int]) -> ActionSequence:
        lengths = []
        for part, part_ids, vocab in (
            ("primitive", prims, self.primitives),
            ("reference", refs, self.references),
        ):
            n = next((j for j, v in enumerate(part_ids) if v == PAD), len(part_ids))
            if any(v != PAD for v in part_ids[n:]):
                raise ValueError(
                    f"row {i} of the encoding is invalid: its {part} ids {part_ids} hold an "
                    f"id after the padding {PAD}; padding must only come at the end"
                )
            bad = [v for v in part_ids[:n] if not 0 <= v < len(vocab)]
            if bad:
                raise ValueError(
                    f"row {i} of the encoding is invalid: {part} id {bad[0]} is out of "
                    f"range; valid {part} ids are 0..{len(vocab) - 1} and {PAD} for padding"
                )
            lengths.append(n)
        if lengths[0] != lengths[1]:
            raise ValueError(
                f"row {i} of the encoding is invalid: {lengths[0]} primitive ids but "
                f"{lengths[1]} reference ids; every step needs one of each"
            )
        if lengths[0] == 0:
            raise ValueError(f"row {i} of the encoding is invalid: it encodes an empty sequence")
        return ActionSequence(
            Step(self.primitives[p], self.references[r])
            for p, r in zip(prims[: lengths[0]], refs[: lengths[0]], strict=True)
        )

    # ---------------------------------------------------------- neighbourhood
    def neighbors(self, seq: ActionSequence) -> list[ActionSequence]:
        """Every distinct sequence one edit away from ``seq``, within ``max_length``.

        An edit substitutes one step's primitive and/or reference point, inserts
        one step anywhere, or deletes one step (never the last remaining one).
        ``seq`` itself is not included. The order is deterministic: substitutions
        by position, then insertions, then deletions.

        Returns:
            A non-empty list of sequences.
        """
        self.validate(seq)
        steps = seq.steps
        vocabulary = self.steps
        seen = {seq}
        out: list[ActionSequence] = []

        def add(candidate: tuple[Step, ...]) -> None:
            new = ActionSequence(candidate)
            if new not in seen:
                seen.add(new)
                out.append(new)

        for i, old in enumerate(steps):
            for step in vocabulary:
                if step != old:
                    add((*steps[:i], step, *steps[i + 1 :]))
        if len(steps) < self.max_length:
            for i in range(len(steps) + 1):
                for step in vocabulary:
                    add((*steps[:i], step, *steps[i:]))
        if len(steps) > 1:
            for i in range(len(steps)):
                add(steps[:i] + steps[i + 1 :])
        if not out:  # pragma: no cover - only a one-symbol, length-1 space
            raise ValueError(
                f"sequence {str(seq)!r} has no neighbours in a space with one step and "
                f"max_length={self.max_length}"
            )
        return out

    def encode_neighbors(
        self,
        seq: ActionSequence,
        include_self: bool = False,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> Tensor:
        """The encoding of :meth:`neighbors`, built without sequence objects.

        Row ``j`` equals ``encode(neighbors(seq))[j]``; with ``include_self`` the
        first row is ``seq`` itself. This is the hot path of the neighbourhood
        search (about a thousand candidates per episode); decode only the rows
        you need.

        Returns:
            A ``b x 2*max_length`` tensor.
        """
        self.validate(seq)
        n, L = len(seq), self.max_length
        p = np.array([self._primitive_id[x] for x in seq.primitives], dtype=np.int64)
        r = np.array([self._reference_id[x] for x in seq.references], dtype=np.int64)
        vocab_p = np.repeat(np.arange(len(self.primitives)), len(self.references))
        vocab_r = np.tile(np.arange(len(self.references)), len(self.primitives))
        n_vocab = vocab_p.shape[0]
        blocks = []
        for i in range(n):  # substitutions
            bp = np.repeat(p[None, :], n_vocab, 0)
            br = np.repeat(r[None, :], n_vocab, 0)
            bp[:, i], br[:, i] = vocab_p, vocab_r
            blocks.append((bp, br))
        if n < L:  # insertions
            for i in range(n + 1):
                bp = np.concatenate(
                    [
                        np.repeat(p[None, :i], n_vocab, 0),
                        vocab_p[:, None],
                        np.repeat(p[None, i:], n_vocab, 0),
                    ],
                    1,
                )
                br = np.concatenate(
                    [
                        np.repeat(r[None, :i], n_vocab, 0),
                        vocab_r[:, None],
                        np.repeat(r[None, i:], n_vocab, 0),
                    ],
                    1,
                )
                blocks.append((bp, br))
        if n > 1:  # deletions
            keep = ~np.eye(n, dtype=bool)
            blocks.append(
                (
                    np.broadcast_to(p, (n, n))[keep].reshape(n, n - 1),
                    np.broadcast_to(r, (n, n))[keep].reshape(n, n - 1),
                )
            )
        rows = [self._pad_rows(p[None, :], r[None, :])]
        rows += [self._pad_rows(bp, br) for bp, br in blocks]
        table = np.concatenate(rows, 0)
        # Drop repeats (keeping first occurrences, and so the order of neighbors()).
        _, first = np.unique(table, axis=0, return_index=True)
        first.sort()
        if not include_self:
            first = first[1:]
        return torch.as_tensor(table[first], dtype=dtype, device=device)

    def _pad_rows(self, prim: np.ndarray, ref: np.ndarray) -> np.ndarray:
        pad = np.full((prim.shape[0], self.max_length - prim.shape[1]), PAD, dtype=np.int64)
        return np.concatenate([prim, pad, ref, pad], 1)

    def __repr__(self) -> str:
        return (
            f"ActionSpace(primitives={list(self.primitives)}, "
            f"references={list(self.references)}, max_length={self.max_length})"
        )


def unique_codes(codes: Tensor) -> tuple[Tensor, Tensor]:
    """``torch.unique(codes, dim=0, return_inverse=True)`` for encodings, without its cost.

    Rows of ids (``PAD`` or more) become a few int64 keys, the leading column
    the most significant digit, so that sorting the keys sorts the rows as
    ``torch.unique`` does: the result is the same, in the same order.
    Anything else (fractions, ids below ``PAD``, a GPU tensor) goes to
    ``torch.unique`` itself.

    Args:
        codes: A ``n x k`` tensor.

    Returns:
        The ``U x k`` distinct rows in ascending order and, per row, its index
        among them (``n``, int64).
    """
    if codes.dim() != 2 or codes.device.type != "cpu" or codes.shape[0] == 0 or codes.shape[1] == 0:
        return torch.unique(codes, dim=0, return_inverse=True)
    values = codes.detach().numpy()
    digits = values.astype(np.int64) - PAD
    if not np.array_equal(digits + PAD, values) or int(digits.min()) < 0:
        return torch.unique(codes, dim=0, return_inverse=True)
    base = int(digits.max()) + 1
    width = max(1, int(62 // max(1.0, np.log2(base))) if base > 1 else codes.shape[1])
    while width > 1 and base**width >= 2**62:
        width -= 1
    keys = []
    for start in range(0, digits.shape[1], width):
        block = digits[:, start : start + width]
        powers = base ** np.arange(block.shape[1] - 1, -1, -1, dtype=np.int64)
        keys.append(block @ powers)
    order = np.lexsort(keys[::-1])  # lexsort's last key is the primary one
    sorted_keys = np.stack([k[order] for k in keys])
    new = np.ones(order.shape[0], dtype=bool)
    new[1:] = (sorted_keys[:, 1:] != sorted_keys[:, :-1]).any(0)
    inverse = np.empty(order.shape[0], dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    first = torch.from_numpy(order[new])
    return codes[first], torch.from_numpy(inverse)
