"""Which elements own a live grain cell: all of them, those in a region, or those whose
accumulated deviatoric strain γ has crossed a threshold (switched on when crossed, and kept)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from granular_ms.errors import InputError

RULES = ("all", "region", "gamma")


@dataclass
class HotElements:
    """The rule that makes an element hot.

    Attributes:
        rule: ``"all"``, ``"region"`` (centre inside the box ``region``) or ``"gamma"`` (the
            element's mean γ has reached ``threshold`` at some step).
        region: ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``, m, for ``"region"``.
        threshold: γ (dimensionless) for ``"gamma"``.
    """

    rule: str = "all"
    region: np.ndarray | None = None
    threshold: float | None = None
    _latched: set = field(default_factory=set, repr=False)

    def __post_init__(self):
        if self.rule not in RULES:
            raise InputError(f"[provider] hot = {self.rule!r}; expected one of {', '.join(RULES)}")
        if self.rule == "region":
            if self.region is None:
                raise InputError("[provider] hot = \"region\" needs "
                                 "'region' = [[xmin, ymin, zmin], [xmax, ymax, zmax]] (m)")
            self.region = np.asarray(self.region, dtype=float)
            if self.region.shape != (2, 3) or not np.all(self.region[1] >= self.region[0]):
                raise InputError("[provider] region: expected [[xmin, ymin, zmin], [xmax, ymax, zmax]] with max >= min")
        if self.rule == "gamma" and (self.threshold is None or not np.isfinite(self.threshold) or self.threshold < 0):
            raise InputError("[provider] hot = \"gamma\" needs a finite 'threshold' >= 0")

    def select(self, ids: np.ndarray, centres: np.ndarray, gamma: np.ndarray) -> np.ndarray:
        """Mask of the hot elements among ``ids`` (centres ``(m, 3)`` m, mean γ ``(m,)``)."""
        if self.rule == "all":
            return np.ones(len(ids), dtype=bool)
        if self.rule == "region":
            lo, hi = self.region
            return np.all((centres >= lo) & (centres <= hi), axis=1)
        crossed = np.asarray(gamma) >= self.threshold
        self._latched.update(int(i) for i in np.asarray(ids)[crossed])
        return np.isin(ids, list(self._latched))

    @property
    def latched(self) -> list[int]:
        """The ids of the elements made hot by the γ threshold so far, sorted (for a checkpoint)."""
        return sorted(self._latched)

    def restore(self, latched) -> None:
        """Take the latched elements of a checkpoint (:attr:`latched`) as this rule's own."""
        self._latched = {int(i) for i in latched}
