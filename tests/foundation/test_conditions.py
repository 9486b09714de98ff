"""Counterbalancing: Williams properties, full permutations, replacement of excluded slots."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest
from hypothesis import given
from hypothesis import strategies as st

from study_app.conditions import (
    Design,
    all_permutations,
    allocated_order,
    balanced_latin_square,
    conditions_from_factors,
    next_slot,
    order_balance,
)
from study_app.protocol import Factor, load_protocol
from study_app.settings import DEFAULT_PROTOCOL_PATH


@pytest.mark.parametrize("n", range(2, 9))
def test_williams_square_balances_positions_and_carry_over(n: int) -> None:
    rows = balanced_latin_square(n)
    assert len(rows) == (n if n % 2 == 0 else 2 * n)
    for row in rows:
        assert sorted(row) == list(range(n))
    # Each block of n rows is a Latin square: every condition once in every position.
    for block_start in range(0, len(rows), n):
        block = rows[block_start : block_start + n]
        for position in range(n):
            assert sorted(row[position] for row in block) == list(range(n))
    # Over all rows every ordered pair (a directly followed by b) appears equally often:
    # exactly once for even n; for odd n, twice over the 2n rows (once per n in the sense of
    # the design's carry-over balance).
    pairs = Counter((row[i], row[i + 1]) for row in rows for i in range(n - 1))
    expected = 1 if n % 2 == 0 else 2
    assert set(pairs) == {(a, b) for a in range(n) for b in range(n) if a != b}
    assert set(pairs.values()) == {expected}


@pytest.mark.parametrize("n", range(2, 9))
@pytest.mark.parametrize("n_participants", [1, 5, 17, 40])
def test_any_number_of_participants_cycles_the_orders(n: int, n_participants: int) -> None:
    factor = Factor(id="f", label="F", short="F", levels=tuple(f"l{i}" for i in range(n)))
    conditions = conditions_from_factors([factor])
    design = Design(
        conditions=tuple(conditions),
        orders=tuple(tuple(row) for row in balanced_latin_square(n)),
    )
    schedule = design.schedule(n_participants)
    assert len(schedule) == n_participants
    for k, order in enumerate(schedule):
        assert order == design.labels_for_slot(k % len(design.orders))
        assert sorted(order) == sorted(c.label for c in conditions)
    # Deterministic: the k-th participant always gets the same order.
    assert design.schedule(n_participants) == schedule


def test_paper_design_has_four_conditions_and_four_orders() -> None:
    design = Design.from_protocol(load_protocol(DEFAULT_PROTOCOL_PATH).protocol)
    on_on, on_off = "rotation=on,slide=on", "rotation=on,slide=off"
    off_on, off_off = "rotation=off,slide=on", "rotation=off,slide=off"
    assert [c.label for c in design.conditions] == [on_on, on_off, off_on, off_off]
    assert design.condition("rotation=on,slide=off").as_dict() == {"rotation": "on", "slide": "off"}
    assert len(design.orders) == 4
    assert design.schedule(4) == [
        [on_on, on_off, off_off, off_on],
        [on_off, off_on, on_on, off_off],
        [off_on, off_off, on_off, on_on],
        [off_off, on_on, off_on, on_off],
    ]


def test_full_permutation_lists_every_order_once() -> None:
    rows = all_permutations(4)
    assert len(rows) == 24
    assert len({tuple(r) for r in rows}) == 24
    assert {tuple(r) for r in rows} == set(itertools.permutations(range(4)))


def test_excluded_participants_slot_goes_to_the_next_enrolled() -> None:
    held = {0, 1, 2, 3, 4}
    assert next_slot(held) == 5
    held.discard(2)  # participant in slot 2 excluded (sensor fault)
    assert next_slot(held) == 2
    held.add(2)
    assert next_slot(held) == 5


def test_replacement_keeps_the_analysed_set_balanced() -> None:
    # Simulate the paper: 25 recruited, two excluded mid-study, replaced as they go.
    held: dict[str, int] = {}
    statuses: dict[str, str] = {}
    for index in range(26):
        code = f"P{index:02d}"
        held[code] = next_slot(slot for c, slot in held.items() if statuses[c] != "excluded")
        statuses[code] = "completed"
        if code in {"P03", "P10"}:
            statuses[code] = "excluded"
    completed_slots = [held[c] for c, s in statuses.items() if s == "completed"]
    assert sorted(completed_slots) == list(range(24))
    balance = order_balance([slot % 4 for slot in completed_slots], 4)
    assert balance == {0: 6, 1: 6, 2: 6, 3: 6}


def test_order_balance_refuses_unknown_orders() -> None:
    with pytest.raises(ValueError, match="outside 0..3"):
        order_balance([0, 7], 4)


@pytest.mark.parametrize("bad", [0, -1])
def test_square_needs_a_condition(bad: int) -> None:
    with pytest.raises(ValueError, match="at least 1"):
        balanced_latin_square(bad)


@given(
    seed=st.integers(min_value=0, max_value=2**62),
    n_orders=st.integers(min_value=1, max_value=24),
    n_blocks=st.integers(min_value=1, max_value=6),
)
def test_permuted_blocks_use_every_order_once_per_block(
    seed: int, n_orders: int, n_blocks: int
) -> None:
    slots = range(n_orders * n_blocks)
    drawn = [allocated_order(k, n_orders, seed) for k in slots]
    for block in range(n_blocks):
        assert sorted(drawn[block * n_orders : (block + 1) * n_orders]) == list(range(n_orders))
    assert drawn == [allocated_order(k, n_orders, seed) for k in slots]  # deterministic


def test_the_enrolment_order_does_not_tell_the_order() -> None:
    """Over many studies (seeds), the first participant's order is uniform over the four -
    what a blinded experimenter who knows only the enrolment order can guess: a quarter."""
    counts = [0, 0, 0, 0]
    for seed in range(4000):
        counts[allocated_order(0, 4, seed)] += 1
    assert all(abs(c - 1000) < 5 * (4000 * 0.25 * 0.75) ** 0.5 for c in counts), counts
    assert [allocated_order(k, 4, None) for k in range(8)] == [0, 1, 2, 3, 0, 1, 2, 3]
