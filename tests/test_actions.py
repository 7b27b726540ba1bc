from __future__ import annotations

import itertools
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from ilrl.actions import PAD, ActionSequence, ActionSpace, Step, unique_codes
from ilrl.tasks.tabletop.vocabulary import PRIMITIVES, REFERENCES, action_space

TEXT = "grasp:start_0 displace:target_0 retract:rest"


def random_sequence(space: ActionSpace, rng: random.Random, max_len: int | None = None):
    n = rng.randint(1, max_len or space.max_length)
    return ActionSequence(
        Step(rng.choice(space.primitives), rng.choice(space.references)) for _ in range(n)
    )


def edit_distance(a, b) -> int:
    """Levenshtein distance over whole steps (substituting a step costs 1)."""
    d = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        prev, d[0] = d[0], i
        for j, y in enumerate(b, 1):
            prev, d[j] = d[j], min(d[j] + 1, d[j - 1] + 1, prev + (x != y))
    return d[-1]


class TestStepAndSequence:
    def test_parse_roundtrip(self):
        seq = ActionSequence.parse(TEXT)
        assert str(seq) == TEXT
        assert ActionSequence.parse(str(seq)) == seq
        assert seq.primitives == ("grasp", "displace", "retract")
        assert seq.references == ("start_0", "target_0", "rest")
        assert seq[1] == Step("displace", "target_0")
        assert eval(repr(seq)) == seq

    def test_immutable_and_hashable(self):
        a = ActionSequence.parse(TEXT)
        b = ActionSequence([("grasp", "start_0"), ("displace", "target_0"), ("retract", "rest")])
        assert a == b and hash(a) == hash(b)
        assert len({a, b}) == 1
        with pytest.raises(AttributeError):
            a._steps = ()  # type: ignore[misc]
        with pytest.raises(TypeError):
            a[0] = Step("push", "rest")  # type: ignore[index]
        step = Step("grasp", "start_0")
        with pytest.raises(AttributeError):
            step.primitive = "push"  # type: ignore[misc]

    @pytest.mark.parametrize(
        "text, message",
        [
            ("", "at least one step"),
            ("   ", "at least one step"),
            ("grasp", "malformed step 'grasp'"),
            ("grasp:start_0 push", "malformed step 'push'"),
            ("grasp::start_0", "malformed step"),
            (":start_0", "malformed step"),
            ("grasp:", "malformed step"),
        ],
    )
    def test_malformed_text(self, text, message):
        with pytest.raises(ValueError, match=message):
            ActionSequence.parse(text)

    def test_empty_sequence(self):
        with pytest.raises(ValueError, match="at least one step"):
            ActionSequence([])

    def test_wrong_types(self):
        with pytest.raises(TypeError, match=r"ActionSequence\.parse"):
            ActionSequence(TEXT)  # type: ignore[arg-type]
        with pytest.raises(TypeError, match="Step objects"):
            ActionSequence(["grasp:start_0"])  # type: ignore[list-item]
        with pytest.raises(TypeError):
            Step("grasp", 3)  # type: ignore[arg-type]


class TestSpaceValidation:
    space = action_space(max_length=4)

    def test_tabletop_vocabulary(self):
        assert self.space.primitives == PRIMITIVES == ("grasp", "displace", "push", "retract")
        assert len(REFERENCES) == 13 and "start_2" in REFERENCES and "store_b_1" in REFERENCES
        assert self.space.dim == 8

    def test_unknown_primitive(self):
        with pytest.raises(ValueError, match=r"step 2 \(jump:rest\).*'jump'.*'grasp'"):
            self.space.parse("grasp:start_0 jump:rest")

    def test_unknown_reference(self):
        with pytest.raises(ValueError, match=r"unknown reference point 'moon'.*'start_0'"):
            self.space.encode([ActionSequence.parse("grasp:moon")])

    def test_too_long(self):
        seq = ActionSequence.parse(" ".join(["retract:rest"] * 5))
        with pytest.raises(ValueError, match="5 steps, more than max_length=4"):
            self.space.encode([seq])

    def test_bad_spaces(self):
        with pytest.raises(ValueError, match="distinct"):
            ActionSpace(["a", "a"], ["r"])
        with pytest.raises(ValueError, match="max_length"):
            ActionSpace(["a"], ["r"], max_length=0)
        with pytest.raises(ValueError, match="at least one"):
            ActionSpace([], ["r"])
        with pytest.raises(ValueError, match="not a valid name"):
            ActionSpace(["a b"], ["r"])


class TestEncoding:
    space = action_space(max_length=4)

    def test_layout(self):
        X = self.space.encode([ActionSequence.parse("push:target_1 retract:rest")])
        assert X.dtype == torch.float64
        assert X.tolist() == [[2, 3, PAD, PAD, 4, 12, PAD, PAD]]

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_roundtrip_random(self, dtype):
        rng = random.Random(0)
        seqs = [random_sequence(self.space, rng) for _ in range(200)]
        X = self.space.encode(seqs, dtype=dtype)
        assert X.shape == (200, 8) and X.dtype == dtype
        assert self.space.decode(X) == seqs

    def test_single_and_empty(self):
        seq = ActionSequence.parse("grasp:start_0")
        assert self.space.encode(seq).shape == (1, 8)
        assert self.space.decode(self.space.encode(seq)[0]) == [seq]
        assert self.space.encode([]).shape == (0, 8)

    @pytest.mark.parametrize(
        "row, message",
        [
            ([0, PAD, 1, PAD, 0, PAD, 0, PAD], "after the padding"),
            ([0, 1, PAD, PAD, 0, PAD, PAD, PAD], "2 primitive ids but 1 reference ids"),
            ([0.5, PAD, PAD, PAD, 0, PAD, PAD, PAD], "non-integer"),
            ([4, PAD, PAD, PAD, 0, PAD, PAD, PAD], "primitive id 4 is out of range"),
            ([0, PAD, PAD, PAD, 13, PAD, PAD, PAD], "reference id 13 is out of range"),
            ([-2, PAD, PAD, PAD, 0, PAD, PAD, PAD], "primitive id -2 is out of range"),
            ([PAD] * 8, "empty sequence"),
            ([float("nan"), PAD, PAD, PAD, 0, PAD, PAD, PAD], "non-finite"),
        ],
    )
    def test_invalid_rows(self, row, message):
        X = torch.tensor([[0, PAD, PAD, PAD, 0, PAD, PAD, PAD], row], dtype=torch.float64)
        with pytest.raises(ValueError, match=f"row 1 .*{message}|{message}"):
            self.space.decode(X)

    def test_wrong_width(self):
        with pytest.raises(ValueError, match="n x 8"):
            self.space.decode(torch.zeros(2, 6))


class TestNeighbors:
    def brute_force(self, space: ActionSpace, seq: ActionSequence) -> set[ActionSequence]:
        """All sequences of length len(seq)-1 .. len(seq)+1 at step edit distance 1."""
        out = set()
        steps = space.steps
        for n in range(max(1, len(seq) - 1), min(space.max_length, len(seq) + 1) + 1):
            for cand in itertools.product(steps, repeat=n):
                if edit_distance(seq.steps, cand) == 1:
                    out.add(ActionSequence(cand))
        return out

    @pytest.mark.parametrize("text", ["a:x", "a:x b:y", "b:y b:y", "a:x b:x a:y"])
    def test_equals_brute_force(self, text):
        space = ActionSpace(["a", "b"], ["x", "y"], max_length=3)
        seq = space.parse(text)
        neighbours = space.neighbors(seq)
        assert len(neighbours) == len(set(neighbours)), "duplicates"
        assert seq not in neighbours
        assert set(neighbours) == self.brute_force(space, seq)

    def test_counts_tabletop(self):
        space = action_space(max_length=12)
        seq = ActionSequence.parse(TEXT)
        neighbours = space.neighbors(seq)
        n_steps = 4 * 13
        subs = 3 * (n_steps - 1)
        assert all(len(n) in (2, 3, 4) for n in neighbours)
        assert sum(len(n) == 3 for n in neighbours) == subs
        assert sum(len(n) == 2 for n in neighbours) == 3  # three distinct deletions
        # Inserting s at i and at i+1 coincide when s equals the step between them.
        assert sum(len(n) == 4 for n in neighbours) == 4 * n_steps - 3
        assert all(edit_distance(seq.steps, n.steps) == 1 for n in neighbours)

    def test_max_length_respected(self):
        space = ActionSpace(["a", "b"], ["x"], max_length=2)
        neighbours = space.neighbors(space.parse("a:x b:x"))
        assert all(len(n) <= 2 for n in neighbours)
        single = space.neighbors(space.parse("a:x"))
        assert single and all(1 <= len(n) <= 2 for n in single)

    @pytest.mark.parametrize(
        ("primitives", "references", "max_length", "text"),
        [
            (["a", "b"], ["x", "y"], 4, "a:x"),
            (["a", "b"], ["x", "y"], 4, "a:x a:x b:y"),
            (["a", "b"], ["x", "y"], 3, "a:x b:y b:x"),  # at max_length: no insertion
            (["a", "b", "c"], ["x"], 3, "c:x a:x"),
            (["a"], ["x", "y", "z"], 2, "a:y"),
        ],
    )
    def test_brute_force_one_edit_neighbourhood(self, primitives, references, max_length, text):
        """Every sequence of the space at step edit distance 1, found by enumeration."""
        space = ActionSpace(primitives, references, max_length=max_length)
        seq = space.parse(text)
        vocabulary = [Step(p, r) for p in primitives for r in references]
        expected = {
            ActionSequence(steps)
            for n in range(max(1, len(seq) - 1), min(max_length, len(seq) + 1) + 1)
            for steps in itertools.product(vocabulary, repeat=n)
            if edit_distance(seq.steps, steps) == 1
        }
        neighbours = space.neighbors(seq)
        assert len(neighbours) == len(set(neighbours))  # no duplicates
        assert set(neighbours) == expected

    def test_the_order_is_the_same_in_every_process(self):
        """No set or hash order leaks in: another hash seed gives the same list."""
        code = (
            "from ilrl.actions import ActionSequence\n"
            "from ilrl.tasks.tabletop.vocabulary import action_space\n"
            f"seq = ActionSequence.parse({TEXT!r})\n"
            "print([str(n) for n in action_space().neighbors(seq)])"
        )
        outs = []
        for hash_seed in ("1", "2"):
            src = str(Path(__file__).resolve().parents[1] / "src")
            env = {**os.environ, "PYTHONHASHSEED": hash_seed, "PYTHONPATH": src}
            proc = subprocess.run(
                [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
            )
            outs.append(proc.stdout)
        space = action_space()
        here = [str(n) for n in space.neighbors(ActionSequence.parse(TEXT))]
        assert outs[0] == outs[1] == f"{here}\n"
        # Substitutions by position first, then insertions, then deletions.
        lengths = [len(n.split()) for n in here]
        n = len(TEXT.split())
        first_insertion = lengths.index(n + 1)
        assert set(lengths[:first_insertion]) == {n}
        assert lengths[-(n):] == [n - 1] * n and set(lengths[first_insertion:-n]) == {n + 1}


@pytest.mark.parametrize("max_length", [1, 3, 12])
def test_encode_neighbors_matches_neighbors(max_length):
    space = action_space(max_length=max_length)
    rng = random.Random(max_length)
    for _ in range(20):
        seq = random_sequence(space, rng)
        expected = space.encode(space.neighbors(seq))
        assert torch.equal(space.encode_neighbors(seq), expected)
        with_self = space.encode_neighbors(seq, include_self=True, dtype=torch.float32)
        assert with_self.dtype == torch.float32
        assert torch.equal(with_self[0], space.encode(seq)[0].float())
        assert torch.equal(with_self[1:].double(), expected)


@pytest.mark.parametrize("dtype", [torch.bool, torch.complex64, torch.complex128])
def test_decode_refuses_bool_and_complex_encodings(dtype):
    # Issue 16: complex and bool tensors were accepted and silently cast.
    space = ActionSpace(["grasp", "push"], ["a", "b"], max_length=2)
    X = space.encode([ActionSequence.parse("grasp:a")]).to(dtype)
    with pytest.raises(TypeError, match="real-valued encoding"):
        space.decode(X)


def test_a_spaces_messages_count_steps_from_1_in_its_own_vocabulary():
    space = ActionSpace(["grasp", "push"], ["start_0", "rest"], max_length=3)
    with pytest.raises(ValueError, match=r"^step 2 \(jump:rest\) has unknown primitive 'jump'"):
        space.parse("grasp:start_0 jump:rest")
    with pytest.raises(ValueError, match=r"^step 1 \(grasp:moon\) has unknown reference point"):
        space.parse("grasp:moon")
    with pytest.raises(ValueError) as caught:
        space.parse("grasp:start_0 push")
    assert str(caught.value).endswith("of the task, e.g. 'grasp:start_0'")
    with pytest.raises(ValueError) as caught:
        space.parse("  ")
    assert str(caught.value).endswith("separated by spaces, e.g. 'grasp:start_0'")


# ------------------------------------------------------------- unique_codes
@pytest.mark.parametrize(
    ("n", "k", "ids"), [(5000, 24, 14), (100, 3, 2), (1, 5, 1), (700, 30, 300), (50, 2, 1)]
)
def test_unique_codes_equal_torch_unique_in_order(n, k, ids):
    g = torch.Generator().manual_seed(n + k)
    codes = torch.randint(-1, ids, (n, k), generator=g).to(torch.float64)
    codes = torch.cat([codes, codes[: n // 3]])  # repeats, as experience has
    expected = torch.unique(codes, dim=0, return_inverse=True)
    got = unique_codes(codes)
    assert torch.equal(got[0], expected[0]) and torch.equal(got[1], expected[1])


def test_unique_codes_pass_what_is_not_an_encoding_to_torch():
    for codes in (torch.tensor([[0.5, 1.0], [0.5, 1.0]]), torch.tensor([[-2.0], [3.0]])):
        expected = torch.unique(codes, dim=0, return_inverse=True)
        got = unique_codes(codes)
        assert torch.equal(got[0], expected[0]) and torch.equal(got[1], expected[1])
    empty = unique_codes(torch.zeros(0, 4))
    assert empty[0].shape == (0, 4) and empty[1].shape == (0,)
