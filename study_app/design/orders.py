"""Counterbalanced orders of k conditions and their allocation to slots: pure, deterministic.

orders (Williams, Latin square, all permutations or seeded random) -> the order of the k-th
assignment slot (permuted blocks) -> with excluded participants' slots handed to the next ones
enrolled, so that the analysed set stays balanced.
"""

from __future__ import annotations

import itertools
import random
from collections import Counter
from collections.abc import Iterable

from study_app.design.protocol import Scheme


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


def latin_square(n: int) -> list[list[int]]:
    """The cyclic Latin square over ``n`` conditions: every condition once in every position
    (no carry-over balance; `balanced_latin_square` has it).

    Examples
    --------
    >>> latin_square(3)
    [[0, 1, 2], [1, 2, 0], [2, 0, 1]]
    """
    if n < 1:
        raise ValueError(f"a Latin square needs at least 1 condition, got {n}")
    return [[(row + position) % n for position in range(n)] for row in range(n)]


def random_orders(n: int, *, count: int, seed: int) -> list[list[int]]:
    """``count`` orders of ``n`` conditions drawn independently from ``seed`` (reproducible)."""
    if n < 1:
        raise ValueError(f"need at least 1 condition, got {n}")
    if count < 1:
        raise ValueError(f"need at least 1 order, got {count}")
    return [random.Random(f"order:{seed}:{index}").sample(range(n), n) for index in range(count)]


def order_indices(
    n_conditions: int, scheme: Scheme, *, count: int = 1, seed: int = 0
) -> list[list[int]]:
    """The counterbalancing orders of ``scheme`` over ``n_conditions``; ``count`` and ``seed``:
    how many orders the ``random`` scheme draws, from what."""
    if scheme == "williams":
        return balanced_latin_square(n_conditions)
    if scheme == "latin":
        return latin_square(n_conditions)
    if scheme == "full_permutation":
        return all_permutations(n_conditions)
    if scheme == "random":
        return random_orders(n_conditions, count=count, seed=seed)
    raise ValueError(f"unknown counterbalancing scheme '{scheme}'")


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
