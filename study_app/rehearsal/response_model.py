"""Likert answers of simulated participants, with known condition effects.

Each participant ``i`` has, for a measure, a latent score per condition ``c``::

    latent[i, c] = mean + person[i] + sum_k effect_k * contrast_k(c) + noise[i, c]

with ``person ~ N(0, person_sd)``, ``noise ~ N(0, noise_sd)`` and contrasts coded +-1/2 (on = +1/2),
the interaction as the product of the two codes times 2 so that every effect is the difference
it names. Each item's answer is the latent plus an item offset and item noise, rounded and clipped
to the scale, so floor and ceiling effects are real.

Effects are given as partial eta squared, as papers report them. For a one-df within effect the F
of N participants is ``N * d_z**2`` with ``d_z`` the standardised per-participant contrast, and
``eta_p2 = F / (F + N - 1)``; so ``d_z = sqrt(eta_p2 / (1 - eta_p2) * (N - 1) / N)``, and the
latent effect is ``d_z`` times the standard deviation of the contrast (``noise_sd`` here).

This reads the paper's eta_p2 as the value it *observed* with N = 23, so that a rehearsal of the
paper's size expects the paper's F. ``analysis.power`` reads the same numbers as population
values (``d_z = sqrt(eta_p2 / (1 - eta_p2))``), as a power analysis should; the two differ by
the factor ``sqrt((N - 1) / N)``, about 2% at N = 23.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

# Senft, Satake & Kanda (HRI '20), Sec. 6.2, N = 23: partial eta squared per effect and measure.
PAPER_EFFECTS_ETA_P2: dict[str, dict[str, float]] = {
    "warmth": {"rotation": 0.598, "slide": 0.168, "rotation:slide": 0.033},
    "likeability": {"rotation": 0.244, "slide": 0.002, "rotation:slide": 0.0005},
}
PAPER_N = 23


def eta_p2_to_dz(eta_p2: float, *, n: int = PAPER_N) -> float:
    """Standardised contrast ``d_z`` that gives ``eta_p2`` for a one-df effect with ``n`` people."""
    if not 0 <= eta_p2 < 1:
        raise ValueError(f"partial eta squared must be in [0, 1), got {eta_p2}")
    if n < 2:
        raise ValueError(f"need at least 2 participants, got {n}")
    return math.sqrt(eta_p2 / (1 - eta_p2) * (n - 1) / n)


@dataclass(frozen=True)
class MeasureModel:
    """How one measure's latent score depends on the condition (in scale points)."""

    mean: float = 4.0
    person_sd: float = 0.8
    noise_sd: float = 0.7
    item_sd: float = 0.5
    # effect name ("rotation", "slide", "rotation:slide") -> latent difference on - off
    effects: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class ResponseModel:
    """Latent models per measure; build the paper's with `ResponseModel.from_eta_p2`."""

    measures: Mapping[str, MeasureModel]

    @classmethod
    def from_eta_p2(
        cls,
        effects_eta_p2: Mapping[str, Mapping[str, float]] | None = None,
        *,
        n: int = PAPER_N,
        direction: Mapping[str, Mapping[str, float]] | None = None,
        base: MeasureModel | None = None,
    ) -> ResponseModel:
        """Effects of the given partial eta squared (default: the paper's), on > off.

        ``direction`` may give -1 for an effect that goes the other way.
        """
        effects_eta_p2 = effects_eta_p2 or PAPER_EFFECTS_ETA_P2
        base = base or MeasureModel()
        measures = {}
        for measure, effects in effects_eta_p2.items():
            signs = (direction or {}).get(measure, {})
            latent = {
                effect: signs.get(effect, 1.0) * eta_p2_to_dz(eta, n=n) * base.noise_sd
                for effect, eta in effects.items()
            }
            measures[measure] = MeasureModel(
                mean=base.mean,
                person_sd=base.person_sd,
                noise_sd=base.noise_sd,
                item_sd=base.item_sd,
                effects=latent,
            )
        return cls(measures=measures)

    def scaled(self, factor: float) -> ResponseModel:
        """The same model with every effect multiplied by ``factor`` (0 = no effect at all)."""
        return ResponseModel(
            measures={
                name: MeasureModel(
                    mean=m.mean,
                    person_sd=m.person_sd,
                    noise_sd=m.noise_sd,
                    item_sd=m.item_sd,
                    effects={k: v * factor for k, v in m.effects.items()},
                )
                for name, m in self.measures.items()
            }
        )


def _contrast(effect: str, condition: Mapping[str, str]) -> float | None:
    """The +-1/2 code of ``effect`` in ``condition``; None when the effect is not one of this
    design's on/off factors (a design without that factor: the effect does not apply)."""
    levels = [condition.get(factor) for factor in effect.split(":")]
    if any(level not in ("on", "off") for level in levels):
        return None
    codes = [0.5 if level == "on" else -0.5 for level in levels]
    # A two-way interaction coded as 2 * (a * b) is +-1/2 too, so its effect is a difference of
    # differences over two, like the main effects.
    return float(np.prod(codes) * (2 ** (len(codes) - 1)))


@dataclass
class SimulatedRespondent:
    """One simulated participant: answers every questionnaire they are given."""

    model: ResponseModel
    rng: np.random.Generator
    points: int = 7
    _person: dict[str, float] = field(default_factory=dict)

    def latent(self, measure: str, condition: Mapping[str, str]) -> float:
        spec = self.model.measures.get(measure, MeasureModel())
        if measure not in self._person:
            self._person[measure] = float(self.rng.normal(0.0, spec.person_sd))
        value = spec.mean + self._person[measure]
        for effect, size in spec.effects.items():
            code = _contrast(effect, condition)
            if code is not None:
                value += size * code
        return value + float(self.rng.normal(0.0, spec.noise_sd))

    def answer(
        self,
        *,
        condition: Mapping[str, str],
        items: Sequence[tuple[str, str, bool]],
    ) -> dict[str, int]:
        """Answers (1..points) to ``items`` given as (item_id, measure, reverse_keyed)."""
        latents: dict[str, float] = {}
        answers = {}
        for item_id, measure, reverse_keyed in items:
            if measure not in latents:
                latents[measure] = self.latent(measure, condition)
            spec = self.model.measures.get(measure, MeasureModel())
            value = latents[measure] + float(self.rng.normal(0.0, spec.item_sd))
            keyed = int(np.clip(round(value), 1, self.points))
            # A reverse-keyed item is answered on the flipped scale, so that scoring flips it back.
            answers[item_id] = self.points + 1 - keyed if reverse_keyed else keyed
        return answers
