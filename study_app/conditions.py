"""Moved to `study_app.design` (conditions, orders, design); this name stays for its callers."""

from study_app.design.conditions import Condition, conditions_from_factors
from study_app.design.design import Design
from study_app.design.orders import (
    all_permutations,
    allocated_order,
    balanced_latin_square,
    latin_square,
    next_slot,
    order_balance,
    order_indices,
    random_orders,
)

__all__ = [
    "Condition",
    "Design",
    "all_permutations",
    "allocated_order",
    "balanced_latin_square",
    "conditions_from_factors",
    "latin_square",
    "next_slot",
    "order_balance",
    "order_indices",
    "random_orders",
]
