"""A protocol's design: conditions, orders, groups, and who runs what.

``Design.from_protocol`` is the one place the rest of the app learns the study's structure:
the conditions every participant runs (the within cells, in counterbalanced orders), the
groups of the between factors, and for any slot of the assignment sequence its group and its
order. Assignment slot ``k`` takes cell ``allocated_order(k, groups x orders)`` of permuted
blocks, so each complete block has every group with every order once, and an excluded
participant's slot - group and order - goes to the next one enrolled.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from study_app.design.conditions import Cell, Condition, Group, cells_of, condition_label
from study_app.design.orders import allocated_order, order_indices
from study_app.design.protocol import Factor, Protocol, Scalar

_NO_GROUP = Cell(label="", levels=())


@dataclass(frozen=True)
class Assignment:
    """What the participant in assignment slot ``slot`` runs."""

    slot: int
    order_index: int
    group_index: int
    group: Group
    conditions: tuple[Condition, ...]

    @property
    def labels(self) -> list[str]:
        return [condition.label for condition in self.conditions]


@dataclass(frozen=True)
class Design:
    """A protocol's conditions, counterbalancing orders and between-participant groups."""

    conditions: tuple[Condition, ...]
    orders: tuple[tuple[int, ...], ...]
    groups: tuple[Group, ...] = (_NO_GROUP,)
    factors: tuple[Factor, ...] = field(default=())

    @classmethod
    def from_protocol(cls, protocol: Protocol) -> Design:
        conditions = cells_of(protocol.within_factors)
        scheme = protocol.counterbalancing
        orders = order_indices(
            len(conditions), scheme.scheme, count=protocol.study.target_n, seed=scheme.seed
        )
        return cls(
            conditions=tuple(conditions),
            orders=tuple(tuple(o) for o in orders),
            groups=tuple(cells_of(protocol.between_factors)),
            factors=protocol.factors,
        )

    @property
    def n_cells(self) -> int:
        """Group x order combinations: the size of one balanced block of participants."""
        return len(self.groups) * len(self.orders)

    def condition(self, label: str) -> Condition:
        for condition in self.conditions:
            if condition.label == label:
                return condition
        known = ", ".join(c.label for c in self.conditions)
        raise ValueError(f"no condition labelled '{label}'; the design's conditions: {known}")

    def group(self, label: str) -> Group:
        for group in self.groups:
            if group.label == label:
                return group
        known = ", ".join(g.label for g in self.groups) or "(no between factors)"
        raise ValueError(f"no group labelled '{label}'; the design's groups: {known}")

    def assign(self, slot: int, seed: int | None = None) -> Assignment:
        """The group and order of assignment slot ``slot`` (0-based); ``seed``: the study's
        allocation seed (`allocated_order`)."""
        cell = allocated_order(slot, self.n_cells, seed)
        # Groups interleave, so that consecutive participants alternate between the groups
        # when the allocation is in turn.
        order_index, group_index = divmod(cell, len(self.groups))
        return Assignment(
            slot=slot,
            order_index=order_index,
            group_index=group_index,
            group=self.groups[group_index],
            conditions=tuple(self.conditions[i] for i in self.orders[order_index]),
        )

    def order_for_slot(
        self, slot: int, seed: int | None = None
    ) -> tuple[int, tuple[Condition, ...]]:
        """The order index and conditions of assignment slot ``slot``."""
        assignment = self.assign(slot, seed)
        return assignment.order_index, assignment.conditions

    def labels_for_slot(self, slot: int, seed: int | None = None) -> list[str]:
        return self.assign(slot, seed).labels

    def assignments(self, n_participants: int, seed: int | None = None) -> list[Assignment]:
        """The first ``n_participants`` assignments, nobody excluded."""
        if n_participants < 0:
            raise ValueError(f"number of participants must be >= 0, got {n_participants}")
        return [self.assign(slot, seed) for slot in range(n_participants)]

    def schedule(self, n_participants: int, seed: int | None = None) -> list[list[str]]:
        """Condition labels of the first ``n_participants`` orders, nobody excluded."""
        return [a.labels for a in self.assignments(n_participants, seed)]

    def session_levels(self, condition: Condition, group: Group) -> dict[str, str]:
        """Every factor's level in a session: its condition's and its participant's group's,
        in the protocol's factor order."""
        levels = {**condition.as_dict(), **group.as_dict()}
        order = [f.id for f in self.factors] or list(levels)
        return {factor: levels[factor] for factor in order if factor in levels}

    def overrides_for(self, levels: Mapping[str, str]) -> dict[str, Scalar]:
        """The robot parameter overrides of a session with these factor ``levels``.

        Raises `ValueError` naming the factor when a level is missing or unknown.
        """
        overrides: dict[str, Scalar] = {}
        for factor in self.factors:
            if factor.id not in levels:
                raise ValueError(f"the levels {dict(levels)} do not name factor '{factor.id}'")
            level = levels[factor.id]
            if level not in factor.levels:
                raise ValueError(
                    f"'{level}' is not a level of factor '{factor.id}' {list(factor.levels)}"
                )
            overrides.update(factor.robot.get(level, {}))
        return overrides

    def levels_of_label(self, label: str) -> dict[str, str]:
        """``"step_distance=near,rotation=on"`` -> every factor's level, in protocol order.

        The pairs may come in any order; a design with between factors needs their levels
        too. Raises `ValueError` naming the problem and what the design has.
        """
        known = {f.id: f for f in self.factors}
        levels: dict[str, str] = {}
        for pair in (p.strip() for p in label.split(",") if p.strip()):
            factor, sep, level = pair.partition("=")
            if not sep:
                raise ValueError(f"'{pair}' is not factor=level (e.g. {self.conditions[0].label})")
            factor, level = factor.strip(), level.strip()
            if factor not in known:
                raise ValueError(
                    f"'{factor}' is not a factor of the design; its factors: {', '.join(known)}"
                )
            if factor in levels:
                raise ValueError(f"factor '{factor}' is named twice in '{label}'")
            if level not in known[factor].levels:
                raise ValueError(
                    f"'{level}' is not a level of '{factor}' {list(known[factor].levels)}"
                )
            levels[factor] = level
        missing = [f for f in known if f not in levels]
        if missing:
            hints = ", ".join(f"{f}={'|'.join(known[f].levels)}" for f in missing)
            raise ValueError(f"'{label}' does not give {', '.join(missing)} ({hints})")
        return {f: levels[f] for f in known}

    def full_label(self, levels: Mapping[str, str]) -> str:
        """``factor=level`` pairs of every factor in ``levels``, in the protocol's order."""
        order = [f.id for f in self.factors if f.id in levels] or list(levels)
        return condition_label([(factor, levels[factor]) for factor in order])
