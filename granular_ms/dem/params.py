"""Contact and material parameters of the built-in DEM, with the paper's Table 1 as a named set.

Contact law (linear spring–dashpot with Coulomb friction, per sphere pair):

- normal force on the first sphere ``-(k_n δ + c_n δ̇) n`` with ``n`` from the first to the second
  centre and overlap ``δ = r_i + r_j - |x_j - x_i|``; ``c_n = 2 ζ_n sqrt(k_n m*)``,
  ``m* = m_i m_j / (m_i + m_j)``, so ``ζ_n`` is the fraction of critical damping;
- tangential force ``k_t ξ + c_t v_t``, ``ξ`` the incremental tangential spring of the contact,
  ``c_t = 2 ζ_t sqrt(k_t m*)``, capped at ``μ_p max(F_n, 0)`` (sliding: spring reset to the cap,
  no dashpot);
- walls: rigid, frictionless, normal spring ``k_wall`` and dashpot ``ζ_wall`` with ``m* = m_i``.

Table 1 of Andrade et al. (2011) gives ``k_n = k_t = 1.0``, ``μ_p = 0.5``, ``c_n = c_t = 0.05``
with the stiffnesses dimensionless. **Stiffness scaling used here:**
``k = k̂ · κ · σ_c · d50`` with the table's ``k̂`` and ``κ = 1000`` by default, so that the mean
overlap is of the order of ``d50 / κ`` (≈ 0.1 % of a diameter) at the confining stress ``σ_c``:
rigid grains in the sense of Roux & Combe. The damping values are read as fractions of critical
damping. :func:`parameter_set` builds it; :data:`PARAMETER_SETS` lists the named sets.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

#: Table 1 of Andrade et al. (2011), dimensionless as printed.
TABLE1 = {"k_n": 1.0, "k_t": 1.0, "mu_p": 0.5, "c_n": 0.05, "c_t": 0.05}

#: Default ``κ`` of the stiffness scaling ``k = k̂ κ σ_c d50``.
DEFAULT_KAPPA = 1000.0


@dataclass(frozen=True)
class ContactParameters:
    """Contact law constants, SI units.

    Attributes: ``kn``, ``kt`` (N/m) normal and tangential spring stiffness; ``mu`` particle
    friction coefficient; ``zeta_n``, ``zeta_t`` damping as fractions of critical; ``kn_wall``
    (N/m) and ``zeta_wall`` for the frictionless walls; ``local_damping`` Cundall's non-viscous
    damping coefficient ``α`` (force ``-α |F| sign(v)`` per component, 0 = off).
    """

    kn: float
    kt: float
    mu: float
    zeta_n: float = 0.05
    zeta_t: float = 0.05
    kn_wall: float | None = None
    zeta_wall: float | None = None
    local_damping: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is not None and (isinstance(value, bool) or not math.isfinite(value)):
                raise ValueError(f"ContactParameters.{f.name} must be a finite number, found {value!r}")
        for name in ("kn", "kt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ContactParameters.{name} must be > 0, found {getattr(self, name)}")
        if self.mu < 0:
            raise ValueError(f"ContactParameters.mu must be >= 0, found {self.mu}")
        for name in ("zeta_n", "zeta_t"):
            if not 0 <= getattr(self, name) < 1:
                raise ValueError(f"ContactParameters.{name} must be in [0, 1), found {getattr(self, name)}")
        if not 0 <= self.local_damping < 1:
            raise ValueError(f"ContactParameters.local_damping must be in [0, 1), found {self.local_damping}")
        if self.kn_wall is None:
            object.__setattr__(self, "kn_wall", self.kn)
        if self.zeta_wall is None:
            object.__setattr__(self, "zeta_wall", self.zeta_n)

    def replace(self, **changes) -> "ContactParameters":
        """A copy with some fields changed (``kn_wall``/``zeta_wall`` kept as they are)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "ContactParameters":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown contact parameter(s) {sorted(unknown)}; expected {sorted(names)}")
        return cls(**d)


def critical_time_step(kn: float, kt: float, m_min: float) -> float:
    """``sqrt(m_min / max(k_n, k_t))`` (s), the time unit the step is a fraction of."""
    return math.sqrt(m_min / max(kn, kt))


def andrade2011(sigma_c: float, d50: float, kappa: float = DEFAULT_KAPPA,
                local_damping: float = 0.0) -> ContactParameters:
    """Table 1 of Andrade et al. (2011) with ``k = k̂ κ σ_c d50`` (see the module docstring).

    ``sigma_c`` is the confining stress magnitude (Pa, > 0), ``d50`` the median diameter (m).
    """
    if not sigma_c > 0 or not d50 > 0 or not kappa > 0:
        raise ValueError(f"andrade2011 needs sigma_c, d50, kappa > 0, found {sigma_c}, {d50}, {kappa}")
    k_ref = kappa * sigma_c * d50
    return ContactParameters(
        kn=TABLE1["k_n"] * k_ref,
        kt=TABLE1["k_t"] * k_ref,
        mu=TABLE1["mu_p"],
        zeta_n=TABLE1["c_n"],
        zeta_t=TABLE1["c_t"],
        local_damping=local_damping,
    )


#: Named parameter sets: name -> factory ``(sigma_c, d50, **kw) -> ContactParameters``.
PARAMETER_SETS = {"andrade2011": andrade2011}


def parameter_set(name: str, sigma_c: float, d50: float, **kw) -> ContactParameters:
    """Build the named parameter set; an unknown name lists the known ones."""
    try:
        factory = PARAMETER_SETS[name]
    except KeyError:
        raise ValueError(f"unknown DEM parameter set {name!r}; known: {sorted(PARAMETER_SETS)}") from None
    return factory(sigma_c, d50, **kw)


__all__ = [
    "DEFAULT_KAPPA",
    "PARAMETER_SETS",
    "TABLE1",
    "ContactParameters",
    "andrade2011",
    "critical_time_step",
    "parameter_set",
]
