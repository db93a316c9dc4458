"""A proportional–integral servo, for holding a grain cell's mean stress by its volume rate.

The law, for a measured value ``y`` (e.g. the mean stress p, Pa) and its target ``y*``::

    e = (y − y*) / scale
    I ← I + e Δt                      (not while the output is saturated and e drives it further)
    u = −gain (e + I / integral_time)  clipped to [−limit, limit]

``u`` is the control rate (e.g. the volumetric strain rate ε̇_v, 1/s). With the project's
sign convention (tension positive) a cell whose p lies above its target (less compressed)
gets ``u < 0``: it is compressed. For a plant ``y = K x``, ``ẋ = u``, the proportional part
alone brings ``y`` to ``y*`` exponentially with the time constant ``scale / (gain K)``; the
integral part removes the steady error a constant disturbance of ``ẋ`` (e.g. dilatancy under
shear) would leave. :func:`gain_for` gives the gain of a wanted time constant.

Anti-windup by conditional integration: while ``u`` is clipped and the error pushes it
further into the limit, ``I`` is not accumulated. The state (``integral``) can be saved and
restored (:meth:`PIServo.state`, :meth:`PIServo.restore`), so that a cell reverted to an
accepted state also reverts its servo. Pure Python; no engine is assumed.
"""

from __future__ import annotations

import math


def gain_for(time_constant: float, stiffness: float, scale: float) -> float:
    """The gain for which ``y = stiffness · x`` relaxes with ``time_constant`` (s) under the
    proportional part: ``scale / (stiffness · time_constant)``."""
    for name, v in (("time_constant", time_constant), ("stiffness", stiffness), ("scale", scale)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"gain_for: {name} must be a finite number > 0, found {v!r}")
    return scale / (stiffness * time_constant)


class PIServo:
    """See the module docstring. ``integral_time`` = inf switches the integral part off."""

    def __init__(self, gain: float, scale: float = 1.0, integral_time: float = math.inf,
                 limit: float = math.inf):
        if not (math.isfinite(gain) and gain > 0):
            raise ValueError(f"PIServo: gain must be a finite number > 0, found {gain!r}")
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"PIServo: scale must be a finite number > 0, found {scale!r}")
        if not integral_time > 0:
            raise ValueError(f"PIServo: integral_time must be > 0 (inf: no integral part), found {integral_time!r}")
        if not limit > 0:
            raise ValueError(f"PIServo: limit must be > 0 (inf: none), found {limit!r}")
        self.gain, self.scale = float(gain), float(scale)
        self.integral_time, self.limit = float(integral_time), float(limit)
        self.integral = 0.0

    def error(self, measured: float, target: float) -> float:
        """The normalised error ``(measured − target) / scale``."""
        return (measured - target) / self.scale

    def __call__(self, measured: float, target: float, dt: float) -> float:
        """The control rate after a time ``dt`` (s) at which ``measured`` was seen."""
        if not (math.isfinite(measured) and math.isfinite(target)):
            raise ValueError(f"PIServo: measured and target must be finite, found {measured!r}, {target!r}")
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"PIServo: dt must be a finite number >= 0, found {dt!r}")
        e = self.error(measured, target)
        candidate = self.integral + e * dt
        u = self._output(e, candidate)
        saturated = abs(u) >= self.limit
        if not (saturated and math.copysign(1.0, -e) == math.copysign(1.0, u)):
            self.integral = candidate
        return self._output(e, self.integral)

    def _output(self, e: float, integral: float) -> float:
        i_part = 0.0 if math.isinf(self.integral_time) else integral / self.integral_time
        u = -self.gain * (e + i_part)
        return max(-self.limit, min(self.limit, u))

    def reset(self) -> None:
        self.integral = 0.0

    def state(self) -> dict:
        return {"integral": self.integral}

    def restore(self, state: dict) -> None:
        self.integral = float(state["integral"])


__all__ = ["PIServo", "gain_for"]
