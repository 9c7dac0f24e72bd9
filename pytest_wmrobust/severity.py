"""One scalar severity per condition: which parameter, its identity end and its most severe end.

Severity ``s`` runs from 0 (the identity: the condition changes nothing) to 1
(the most severe setting searched). Breaking-point bisection and the
directional (DIR) checks both read this table, so "more severe" means the
same thing everywhere. Parameters not named here stay at their defaults,
except ``fixed`` ones, pinned so the response to ``s`` is not hidden by chance
(an occlusion that may not happen at all, for example).

``monotone_until`` bounds where "more severe never shifts the latent less" (the
fuzz suite's DIR check) is expected: while at least half of a frame's pixels
still show the scene. Past it a frame is mostly blank (black, white or
occluded), and a blank frame may sit nearer the clean latent than a half-blank
one, so a reversal there is no finding. Measured on the start frames of the
first 20 tasks of both task sets: an occluder of side 158 px covers half of a
224 px frame; a gain of 0.01 turns 33% (scene-drawer) and 47% (cube) of the
pixels black, 0.005 78% and 98%; a factor of 6 clips every channel of 33% and
8% of the pixels to white, 8 of 67% and 54%. Blur, water drops (which refract,
not blank), frame loss and substitution keep their content over the whole
range. A delay is not expected to hold it anywhere: its shift follows the
recorded motion, not the setting (an entry further back can come from before
the arm turned, nearer the present: on scene-drawer task 39 a 23-step delay
shifts the latent less than a 12-step one, and a 10-step one less than an
8-step one), so ``monotone_until = 0`` and the DIR test skips it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from . import degradations


@dataclass(frozen=True)
class Severity:
    """How condition ``condition`` grows more severe: ``param`` from ``mild`` (s=0) to ``severe`` (s=1)."""

    condition: str
    param: str
    mild: float
    severe: float
    fixed: dict[str, Any] = field(default_factory=dict)
    monotone_until: float = 1.0  # the severity up to which the DIR property is expected (0: nowhere; see above)

    def value(self, s: float) -> float | int:
        """The parameter value at severity ``s`` in [0, 1] (rounded to the parameter's integer or odd grid)."""
        if not 0.0 <= s <= 1.0:
            raise ValueError(f"{self.condition}: severity {s!r} is out of range; valid: numbers in [0, 1]")
        spec = {p.name: p for p in degradations.specs(self.condition)}[self.param]
        raw = self.mild + s * (self.severe - self.mild)
        if spec.odd:
            return int(2 * round((raw - 1) / 2) + 1)
        return round(raw) if spec.integer else float(raw)

    def params(self, s: float) -> dict[str, Any]:
        """Every parameter this severity sets (the swept one and the pinned ones)."""
        return {**self.fixed, self.param: self.value(s)}

    def of(self, params: dict[str, Any]) -> float:
        """The severity in [0, 1] of a parameter dict (inverse of :meth:`value`, before rounding)."""
        return (float(params[self.param]) - self.mild) / (self.severe - self.mild)

    @property
    def reference(self) -> float:
        """The severity of the condition's default (the paper's setting)."""
        default = next(p.default for p in degradations.specs(self.condition) if p.name == self.param)
        return self.of({self.param: default})


class _Table(dict[str, Severity]):
    """The table below, and for any other condition (a user's, a composed one) a severity derived from its specs."""

    def __missing__(self, name: str) -> Severity:
        return derived(name)


def derived(name: str) -> Severity:
    """The severity of a condition the table does not name: its first parameter, from its neutral value (s=0) to
    the end of its range farthest from it (s=1). For a composed condition that is its visual part's first parameter,
    the temporal part held at its default."""
    first = degradations.specs(name)[0]
    far = first.high if abs(first.high - first.neutral) >= abs(first.low - first.neutral) else first.low
    return Severity(name, first.name, first.neutral, far)


SEVERITIES: dict[str, Severity] = _Table(
    (s.condition, s)
    for s in (
        Severity("low_light", "gain", 1.0, 0.0, monotone_until=0.99),  # gain >= 0.01
        Severity("overexposure", "factor", 1.0, 10.0, monotone_until=5 / 9),  # factor <= 6
        Severity("motion_blur", "kernel", 1, 63, {"angle": 0.0}),
        # p pinned to 1: every segment occluded; the DIR range ends at a 158 px occluder (half the frame)
        Severity("transient_occlusion", "size", 1, 224, {"p": 1.0}, monotone_until=157 / 223),
        Severity("water_drop", "coverage", 0.0, 0.6),
        Severity("frame_loss", "p", 0.0, 1.0),
        Severity("substitution_prior", "p", 0.0, 1.0),
        Severity("substitution_current", "p", 0.0, 1.0),
        # delays up to the 30-step pre-roll: beyond it the first window can only repeat the oldest frame
        Severity("delay_5", "steps", 0, 30, monotone_until=0.0),
        Severity("delay_10", "steps", 0, 30, monotone_until=0.0),
    )
)
