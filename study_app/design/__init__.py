"""A study's design as data: protocol file -> factors -> conditions, orders, groups.

- `protocol`: the protocol file's validated models (factors within or between, levels, the
  robot parameter overrides of each level), `load_protocol` / `parse_protocol`;
- `robot_levels`: each level's overrides checked against the robot's parameter models;
- `conditions`: the cells of the within factors (conditions) and between factors (groups);
- `orders`: Williams, Latin, all permutations, seeded random; allocation to slots;
- `design`: `Design.from_protocol`, who runs which group and order.

Nothing outside this package names a factor; it asks the design.
"""

from study_app.design.conditions import Cell, Condition, Group, condition_label
from study_app.design.design import Assignment, Design
from study_app.design.protocol import (
    Factor,
    LoadedProtocol,
    Protocol,
    ProtocolError,
    load_protocol,
    parse_protocol,
)

__all__ = [
    "Assignment",
    "Cell",
    "Condition",
    "Design",
    "Factor",
    "Group",
    "LoadedProtocol",
    "Protocol",
    "ProtocolError",
    "condition_label",
    "load_protocol",
    "parse_protocol",
]
