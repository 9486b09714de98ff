"""Optional quantities that fail become null with a reason, never the end of the analysis.

An effect size's interval, a Bayes factor, a mixed model, a figure or a reliability coefficient
is worth having, but a lab's data set must never lose its ANOVA table because one of them could
not be computed. :func:`attempt` runs such a computation; when it raises, the quantity takes its
fallback (NaN, an empty table) and an :class:`Omission` records what is missing and why. Inside
:func:`collecting` the omissions go to the collector (the report lists them in a sentence each,
the CLI prints them on stderr); outside it, each becomes an :class:`OmittedQuantityWarning`.

The collector is a context variable, so reports built at the same time in different threads or
tasks of the web service keep their own omissions.
"""

from __future__ import annotations

import contextlib
import contextvars
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TypeVar

T = TypeVar("T")


class OmittedQuantityWarning(UserWarning):
    """An optional quantity could not be computed: it is null, and the message says why."""


@dataclass(frozen=True)
class Omission:
    """One quantity left out: ``quantity`` ("the 90% CI of eta_p^2 of rotation"), the
    ``measure`` it belongs to (None for the whole report) and the error's ``reason``."""

    quantity: str
    reason: str
    measure: str | None = None

    def sentence(self) -> str:
        """The report's sentence: "Warmth: the Bayes factors could not be computed (...)"."""
        where = f"{self.measure}: " if self.measure else ""
        return f"{where}{self.quantity} could not be computed ({self.reason}); it is left out."


_COLLECTOR: contextvars.ContextVar[list[Omission] | None] = contextvars.ContextVar(
    "omissions", default=None
)
_MEASURE: contextvars.ContextVar[str | None] = contextvars.ContextVar("measure", default=None)


@contextlib.contextmanager
def collecting() -> Iterator[list[Omission]]:
    """Collect the omissions of the computations inside the block into the list it yields."""
    omissions: list[Omission] = []
    token = _COLLECTOR.set(omissions)
    try:
        yield omissions
    finally:
        _COLLECTOR.reset(token)


@contextlib.contextmanager
def for_measure(measure: str | None) -> Iterator[None]:
    """Omissions inside the block belong to ``measure`` (named in their sentence)."""
    token = _MEASURE.set(measure)
    try:
        yield
    finally:
        _MEASURE.reset(token)


def record_omission(quantity: str, reason: str) -> None:
    """Record that ``quantity`` is left out because of ``reason`` (a collector, else a warning)."""
    omission = Omission(quantity=quantity, reason=reason, measure=_MEASURE.get())
    collector = _COLLECTOR.get()
    if collector is None:
        warnings.warn(omission.sentence(), OmittedQuantityWarning, stacklevel=3)
    elif omission not in collector:
        collector.append(omission)


def attempt(quantity: str, compute: Callable[[], T], fallback: T) -> T:
    """``compute()``, or ``fallback`` with an :class:`Omission` of ``quantity`` if it raises.

    Any ``Exception`` counts: these are optional numbers, and the point is that no fault in
    one of them (a NaN in a root search, a singular matrix, a font without a glyph) reaches the
    ANOVA. ``KeyboardInterrupt`` and ``SystemExit`` still stop the program.

    Examples
    --------
    >>> with collecting() as left_out:
    ...     value = attempt("the ratio", lambda: 1 / 0, float("nan"))
    >>> value, left_out[0].sentence()
    (nan, 'the ratio could not be computed (ZeroDivisionError: division by zero); it is left out.')
    """
    try:
        return compute()
    except Exception as exc:  # noqa: BLE001 - see the docstring: optional quantities only
        record_omission(quantity, f"{type(exc).__name__}: {exc}")
        return fallback
