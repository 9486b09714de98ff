"""The design an analysis follows: factors, within or between, their levels in protocol order.

The analysis reads tidy tables and knows nothing of the web app; this is the small part of a
protocol it needs. :func:`design_from_protocol` takes it from a loaded protocol (anything with
``factors``, each with ``id``, ``levels`` and ``kind``; a factor without ``kind`` is within, as
protocols were before between factors existed).

Effects are named like afex's: factor ids joined by ``:`` (``speed``, ``speed:rotation``), the
factors in protocol order, main effects first, then two-way interactions, and so on.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

FactorKind = Literal["within", "between"]


@dataclass(frozen=True)
class DesignFactor:
    """One factor of the design: its id, whether it varies within or between participants,
    and its levels in the protocol's order."""

    id: str
    kind: FactorKind
    levels: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.kind not in ("within", "between"):
            raise ValueError(f"factor {self.id!r}: kind must be 'within' or 'between'")
        if len(self.levels) < 2 or len(set(self.levels)) != len(self.levels):
            raise ValueError(
                f"factor {self.id!r} needs two or more distinct levels, got {list(self.levels)}"
            )


@dataclass(frozen=True)
class Effect:
    """One effect of the ANOVA: its factors (protocol order) and how many are within."""

    factors: tuple[str, ...]
    within: tuple[str, ...]
    between: tuple[str, ...]

    @property
    def name(self) -> str:
        """afex's name: ``"speed:rotation"``."""
        return ":".join(self.factors)

    @property
    def kind(self) -> str:
        """``"within"``, ``"between"`` or ``"mixed"`` (a within x between interaction)."""
        if not self.between:
            return "within"
        return "between" if not self.within else "mixed"


@dataclass(frozen=True)
class AnalysisDesign:
    """Factors of a study in protocol order; at least one factor, ids unique."""

    factors: tuple[DesignFactor, ...]

    def __post_init__(self) -> None:
        if not self.factors:
            raise ValueError("a design needs at least one factor")
        ids = [f.id for f in self.factors]
        if len(set(ids)) != len(ids):
            raise ValueError(f"factor ids must be unique, got {ids}")

    @classmethod
    def of(
        cls,
        within: Mapping[str, Sequence[str]] | None = None,
        between: Mapping[str, Sequence[str]] | None = None,
        *,
        order: Sequence[str] | None = None,
    ) -> AnalysisDesign:
        """A design from ``{factor: levels}`` mappings; ``order`` is the protocol's factor order
        (default: the within factors, then the between ones)."""
        within = dict(within or {})
        between = dict(between or {})
        clash = set(within) & set(between)
        if clash:
            raise ValueError(f"factor(s) {sorted(clash)} cannot be both within and between")
        names = list(order) if order is not None else [*within, *between]
        if sorted(names) != sorted([*within, *between]):
            raise ValueError(f"order {names} must list every factor once")
        return cls(
            tuple(
                DesignFactor(
                    name,
                    "within" if name in within else "between",
                    tuple(str(v) for v in (within[name] if name in within else between[name])),
                )
                for name in names
            )
        )

    @property
    def names(self) -> list[str]:
        return [f.id for f in self.factors]

    @property
    def within(self) -> dict[str, tuple[str, ...]]:
        """Within factors -> levels, protocol order."""
        return {f.id: f.levels for f in self.factors if f.kind == "within"}

    @property
    def between(self) -> dict[str, tuple[str, ...]]:
        """Between factors -> levels, protocol order."""
        return {f.id: f.levels for f in self.factors if f.kind == "between"}

    def levels(self, factor: str) -> tuple[str, ...]:
        for f in self.factors:
            if f.id == factor:
                return f.levels
        raise ValueError(f"the design has no factor {factor!r}; it has {self.names}")

    def effects(self) -> list[Effect]:
        """Every effect of the full factorial, main effects first, then by order of interaction,
        factors in protocol order within each."""
        within = set(self.within)
        return [
            Effect(
                factors=combo,
                within=tuple(f for f in combo if f in within),
                between=tuple(f for f in combo if f not in within),
            )
            for size in range(1, len(self.factors) + 1)
            for combo in itertools.combinations(self.names, size)
        ]

    def is_paper_like(self) -> bool:
        """True for a within-only design of one or two factors (what :func:`analysis.anova.rm_anova`
        and the paper's report handle)."""
        return not self.between and len(self.factors) <= 2


def design_from_protocol(protocol: object) -> AnalysisDesign:
    """The design of a loaded protocol: its ``factors`` in order, with ``kind`` (``"within"`` when
    the factor has none) and ``levels``."""
    factors: Iterable[object] = getattr(protocol, "factors", ())
    return AnalysisDesign(
        tuple(
            DesignFactor(
                str(getattr(f, "id")),  # noqa: B009 - any object with the protocol's attributes
                str(getattr(f, "kind", "within")),  # type: ignore[arg-type]
                tuple(str(v) for v in getattr(f, "levels")),  # noqa: B009
            )
            for f in factors
        )
    )
