"""Orders for any number of conditions, groups of between factors, replacement inside a group."""

from __future__ import annotations

import itertools
from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from study_app.design import Design, Factor, parse_protocol
from study_app.design.conditions import cells_of
from study_app.design.orders import (
    balanced_latin_square,
    latin_square,
    order_indices,
    random_orders,
)
from study_app.resources import protocols_dir

BETWEEN = (protocols_dir() / "examples" / "step_distance_between.toml").read_text("utf-8")
SPEED = (protocols_dir() / "examples" / "speed_rotation.toml").read_text("utf-8")


def _design(k_within: list[int], k_between: list[int], scheme: str = "williams") -> Design:
    within = [
        Factor(id=f"w{i}", levels=tuple(f"a{j}" for j in range(k))) for i, k in enumerate(k_within)
    ]
    between = [
        Factor(id=f"b{i}", kind="between", levels=tuple(f"g{j}" for j in range(k)))
        for i, k in enumerate(k_between)
    ]
    conditions = cells_of(within)
    orders = order_indices(len(conditions), scheme, count=5, seed=3)  # type: ignore[arg-type]
    return Design(
        conditions=tuple(conditions),
        orders=tuple(tuple(o) for o in orders),
        groups=tuple(cells_of(between)),
        factors=tuple(within + between),
    )


@pytest.mark.parametrize("n", range(1, 8))
def test_latin_square_has_every_condition_once_per_position(n: int) -> None:
    rows = latin_square(n)
    assert len(rows) == n
    for position in range(n):
        assert sorted(row[position] for row in rows) == list(range(n))


@pytest.mark.parametrize("n", [3, 5, 7])
def test_williams_for_odd_k_takes_two_squares(n: int) -> None:
    rows = balanced_latin_square(n)
    assert len(rows) == 2 * n
    first, second = rows[:n], rows[n:]
    assert second == [list(reversed(row)) for row in first]


def test_random_orders_are_reproducible_permutations() -> None:
    rows = random_orders(6, count=24, seed=11)
    assert rows == random_orders(6, count=24, seed=11)
    assert rows != random_orders(6, count=24, seed=12)
    assert all(sorted(row) == list(range(6)) for row in rows)
    assert len({tuple(r) for r in rows}) > 1


@settings(max_examples=40, deadline=None)
@given(
    k_within=st.lists(st.integers(2, 3), min_size=1, max_size=2),
    k_between=st.lists(st.integers(2, 3), min_size=0, max_size=2),
    scheme=st.sampled_from(["williams", "latin", "random"]),
    seed=st.one_of(st.none(), st.integers(0, 2**62)),
    blocks=st.integers(1, 2),
)
def test_every_block_gives_every_group_every_order_once(
    k_within: list[int], k_between: list[int], scheme: str, seed: int | None, blocks: int
) -> None:
    design = _design(k_within, k_between, scheme)
    assignments = design.assignments(design.n_cells * blocks, seed)
    cells = Counter((a.group_index, a.order_index) for a in assignments)
    assert set(cells) == set(
        itertools.product(range(len(design.groups)), range(len(design.orders)))
    )
    assert set(cells.values()) == {blocks}
    # Groups are balanced after every complete block, so at the end.
    groups = Counter(a.group.label for a in assignments)
    assert set(groups.values()) == {blocks * len(design.orders)}
    for a in assignments:
        assert sorted(a.labels) == sorted(c.label for c in design.conditions)
        levels = design.session_levels(a.conditions[0], a.group)
        assert list(levels) == [f.id for f in design.factors]


def test_between_example_assigns_groups_and_overrides() -> None:
    design = Design.from_protocol(parse_protocol(BETWEEN).protocol)
    assert [g.label for g in design.groups] == ["step_distance=far", "step_distance=near"]
    assert design.n_cells == 4
    in_turn = design.assignments(4, seed=None)
    assert [a.group.label for a in in_turn] == [
        "step_distance=far",
        "step_distance=near",
        "step_distance=far",
        "step_distance=near",
    ]
    levels = design.session_levels(in_turn[1].conditions[0], in_turn[1].group)
    assert levels == {"step_distance": "near", "rotation": "on"}
    assert design.overrides_for(levels) == {
        "planner.step_start_distance_m": 2.5,
        "planner.rotation_enabled": True,
    }
    assert design.full_label(levels) == "step_distance=near,rotation=on"


def test_overrides_for_names_a_missing_or_unknown_level() -> None:
    design = Design.from_protocol(parse_protocol(BETWEEN).protocol)
    with pytest.raises(ValueError, match="do not name factor 'step_distance'"):
        design.overrides_for({"rotation": "on"})
    with pytest.raises(ValueError, match="'close' is not a level of factor 'step_distance'"):
        design.overrides_for({"rotation": "on", "step_distance": "close"})


def test_paper_orders_are_the_same_as_before() -> None:
    # The four Williams rows of the paper's 2 x 2, in the condition order R+S+, R+S-, R-S+,
    # R-S- the app always used: the same orders under the new labels.
    from study_app.settings import DEFAULT_PROTOCOL_PATH

    design = Design.from_protocol(parse_protocol(DEFAULT_PROTOCOL_PATH.read_text()).protocol)
    assert design.orders == ((0, 1, 3, 2), (1, 2, 0, 3), (2, 3, 1, 0), (3, 0, 2, 1))
    assert len(design.groups) == 1 and design.groups[0].label == ""
    for slot in range(8):
        assert design.assign(slot, seed=99).order_index == design.assign(slot, 99).order_index
    # With one group, the allocation is the permuted blocks over orders, as before.
    from study_app.design.orders import allocated_order

    assert [design.assign(s, 7).order_index for s in range(12)] == [
        allocated_order(s, 4, 7) for s in range(12)
    ]


def test_speed_example_has_six_williams_orders() -> None:
    design = Design.from_protocol(parse_protocol(SPEED).protocol)
    pairs = Counter((row[i], row[i + 1]) for row in design.orders for i in range(len(row) - 1))
    assert len(design.orders) == 6 and set(pairs.values()) == {1}
