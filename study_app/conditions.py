"""Conditions and counterbalanced orders: pure and deterministic.

protocol factors -> conditions (full factorial) -> orders (balanced Latin square or all
permutations) -> the order of the k-th participant, with excluded participants' orders handed to
the next ones enrolled so that the analysed set stays balanced.
"""

from __future__ import annotations

import itertools
import random
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

from study_app.protocol import Factor, Protocol

Scheme = Literal["williams", "full_permutation"]


@dataclass(frozen=True)
class Condition:
    """One cell of the within design, e.g. ``R+S-`` = rotation on, slide off."""

    label: str
    levels: tuple[tuple[str, str], ...]  # (factor id, level), in the protocol's factor order

    def level(self, factor_id: str) -> str:
        return dict(self.levels)[factor_id]

    def as_dict(self) -> dict[str, str]:
        return dict(self.levels)

    def is_on(self, factor_id: str) -> bool:
        """True when a two-level on/off factor is ``on`` in this condition."""
        return self.level(factor_id) == "on"


def conditions_from_factors(factors: Sequence[Factor]) -> list[Condition]:
    """The full factorial of ``factors``, in the order of their levels (first factor slowest)."""
    if not factors:
        raise ValueError("a design needs at least one factor")
    conditions = []
    for combination in itertools.product(*(factor.levels for factor in factors)):
        label = "".join(
            f"{factor.short}{factor.symbol(level)}"
            for factor, level in zip(factors, combination, strict=True)
        )
        levels = tuple((f.id, lvl) for f, lvl in zip(factors, combination, strict=True))
        conditions.append(Condition(label=label, levels=levels))
    return conditions


def balanced_latin_square(n: int) -> list[list[int]]:
    """Williams design over ``n`` conditions, as rows of condition indices.

    Every condition stands once in every position, and every condition directly follows every
    other exactly once (carry-over balance). For even ``n`` that takes ``n`` rows; for odd ``n``
    the square and its mirror are needed, ``2n`` rows.

    Examples
    --------
    >>> balanced_latin_square(4)
    [[0, 1, 3, 2], [1, 2, 0, 3], [2, 3, 1, 0], [3, 0, 2, 1]]
    """
    if n < 1:
        raise ValueError(f"a Latin square needs at least 1 condition, got {n}")
    # First row zig-zags 0, 1, n-1, 2, n-2, ...: its successive differences are all distinct
    # modulo n, which is what makes every ordered pair appear exactly once over the rows.
    first_row = [0]
    low, high = 1, n - 1
    for position in range(1, n):
        if position % 2 == 1:
            first_row.append(low)
            low += 1
        else:
            first_row.append(high)
            high -= 1
    rows = [[(value + shift) % n for value in first_row] for shift in range(n)]
    if n % 2 == 1:
        rows += [list(reversed(row)) for row in rows]
    return rows


def all_permutations(n: int) -> list[list[int]]:
    """Every order of ``n`` conditions, in lexicographic order (n! rows)."""
    if n < 1:
        raise ValueError(f"need at least 1 condition, got {n}")
    return [list(order) for order in itertools.permutations(range(n))]


def order_indices(n_conditions: int, scheme: Scheme) -> list[list[int]]:
    """The counterbalancing orders of ``scheme`` over ``n_conditions``."""
    if scheme == "williams":
        return balanced_latin_square(n_conditions)
    if scheme == "full_permutation":
        return all_permutations(n_conditions)
    raise ValueError(f"unknown counterbalancing scheme '{scheme}'")


@dataclass(frozen=True)
class Design:
    """A protocol's conditions and its counterbalancing orders."""

    conditions: tuple[Condition, ...]
    orders: tuple[tuple[int, ...], ...]

    @classmethod
    def from_protocol(cls, protocol: Protocol) -> Design:
        conditions = conditions_from_factors(protocol.factors)
        orders = order_indices(len(conditions), protocol.counterbalancing.scheme)
        return cls(conditions=tuple(conditions), orders=tuple(tuple(o) for o in orders))

    def condition(self, label: str) -> Condition:
        for condition in self.conditions:
            if condition.label == label:
                return condition
        raise ValueError(f"no condition labelled '{label}'")

    def order_for_slot(
        self, slot: int, seed: int | None = None
    ) -> tuple[int, tuple[Condition, ...]]:
        """The order index and conditions of assignment slot ``slot`` (0-based); ``seed``:
        the study's allocation seed (`allocated_order`)."""
        order_index = allocated_order(slot, len(self.orders), seed)
        return order_index, tuple(self.conditions[i] for i in self.orders[order_index])

    def labels_for_slot(self, slot: int, seed: int | None = None) -> list[str]:
        return [condition.label for condition in self.order_for_slot(slot, seed)[1]]

    def schedule(self, n_participants: int, seed: int | None = None) -> list[list[str]]:
        """Condition labels of the first ``n_participants`` orders, nobody excluded."""
        if n_participants < 0:
            raise ValueError(f"number of participants must be >= 0, got {n_participants}")
        return [self.labels_for_slot(slot, seed) for slot in range(n_participants)]


def allocated_order(slot: int, n_orders: int, seed: int | None) -> int:
    """The order index of assignment slot ``slot``: permuted blocks.

    Every block of ``n_orders`` consecutive slots uses every order once (the counterbalancing
    holds after each complete block), in a permutation drawn from ``seed`` and the block
    number - so the enrolment order does not tell anyone the order a participant got (what
    blinding needs: with orders handed out in turn, "the third participant's second session"
    names a condition). ``seed`` None: in turn (slot k gets order k mod n), as studies created
    before allocation seeds keep doing.

    Examples
    --------
    >>> [allocated_order(k, 4, None) for k in range(6)]
    [0, 1, 2, 3, 0, 1]
    >>> sorted(allocated_order(k, 4, 7) for k in range(4))
    [0, 1, 2, 3]
    """
    if slot < 0:
        raise ValueError(f"slot must be >= 0, got {slot}")
    if n_orders < 1:
        raise ValueError(f"need at least one order, got {n_orders}")
    block, within = divmod(slot, n_orders)
    if seed is None:
        return within
    permutation = random.Random(f"{seed}:{block}").sample(range(n_orders), n_orders)
    return permutation[within]


def next_slot(held_slots: Iterable[int]) -> int:
    """The assignment slot of the next participant enrolled.

    ``held_slots`` are the slots of everybody not excluded (enrolled, active or completed). An
    excluded participant's slot is free again, and the lowest free slot is taken first, so the
    participant enrolled after an exclusion runs exactly the order that was lost.
    """
    held = set(held_slots)
    slot = 0
    while slot in held:
        slot += 1
    return slot


def order_balance(completed_order_indices: Iterable[int], n_orders: int) -> dict[int, int]:
    """How many completed participants ran each order (every order listed, zeros included)."""
    counts = Counter(completed_order_indices)
    unknown = [index for index in counts if not 0 <= index < n_orders]
    if unknown:
        raise ValueError(f"order indices {sorted(unknown)} are outside 0..{n_orders - 1}")
    return {index: counts.get(index, 0) for index in range(n_orders)}
