"""The provider → continuum seam: one batched call on arrays, and a few optional hooks.

The continuum asks a :class:`PIVField` for its plastic internal variables (PIVs), the friction
μ and the dilatancy β, at its quadrature points, once per load step (the values are then frozen
within the step). Everything a provider knows — unit cells, shear-band masks, curves — stays
behind this call; a provider never sees dolfinx, and the continuum never knows where the PIVs
come from.

A *live* provider (one whose answer depends on the path the continuum takes, e.g. grain cells
driven by the continuum's strain) may also declare the optional parts of :class:`LiveField`:
a ``comm`` attribute left at ``None``, which the solver sets to its communicator, and
``commit()`` / ``rollback()``, which the solver calls when a step is accepted or cut. Offline
providers (a plain callable, or a class with ``drive`` and ``__call__`` only) need none of it:
:func:`give_comm` and :func:`notify` skip what a provider does not have.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from granular_ms.errors import InputError

#: What drives the look-up: the accumulated deviatoric strain γ at each point, or the sample's.
Drive = Literal["local", "global"]

#: The names of the arrays a PIV field answers, in order.
PIV_NAMES = ("mu", "beta")


@dataclass(frozen=True)
class PointQuery:
    """State of the continuum's quadrature points at the start of a load step.

    Attributes:
        points: quadrature-point coordinates, shape ``(n, 3)``, m (reference configuration).
        cell_centres: centre of the element holding each point, shape ``(n, 3)``, m.
        gamma: accumulated deviatoric strain γ = Σ Δε_s at each point, shape ``(n,)``.
        global_gamma: accumulated deviatoric strain of the whole sample (volume average).
        stage: index of the load step about to be solved (1 for the first).
        bounds: bounding box of the whole FE domain ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``, m.
        strain: accepted (committed) total strain ε at each point, ``(n, 6)`` Mandel, tension
            positive; ``None`` when the query does not come from a solver.
        strain_increment: the accepted strain minus the accepted strain of the previous query
            at each point, ``(n, 6)`` Mandel: the whole last step, also when it was cut into
            sub-steps; zero before the first step and for a repeated query of the same state,
            ``None`` when the query does not come from a solver.
        stress: current (accepted) stress σ at each point, ``(n, 6)`` Mandel, Pa, tension
            positive; ``None`` when the query does not come from a solver.

    The arrays are the query's own copies: a provider may keep them.
    """

    points: np.ndarray
    cell_centres: np.ndarray
    gamma: np.ndarray
    global_gamma: float
    stage: int
    bounds: np.ndarray
    strain: np.ndarray | None = None
    strain_increment: np.ndarray | None = None
    stress: np.ndarray | None = None


@runtime_checkable
class PIVField(Protocol):
    """μ and β at quadrature points. ``drive`` says whether local or global γ is used."""

    drive: Drive

    def __call__(self, query: PointQuery) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(mu, beta)``, each of shape ``(n,)``: μ ≥ 0, β > 0 dilative."""
        ...


@runtime_checkable
class LiveField(PIVField, Protocol):
    """A PIV field that follows the solver's steps (all members optional for a provider)."""

    #: The communicator of the solver's ranks; a provider declares it as ``None`` and the
    #: solver sets it before the first query. Collective work of a provider uses it.
    comm: Any

    def commit(self) -> None:
        """The step the last query was made for is accepted (called once per accepted
        step or sub-step, after the solver committed its state)."""
        ...

    def rollback(self) -> None:
        """The step the last query was made for failed and is cut (or given up); the solver
        solves it again in halves with the same answer, then calls :meth:`commit` per half."""
        ...


def give_comm(field: Any, comm) -> None:
    """Set ``field.comm`` to ``comm`` if the field declares a ``comm`` attribute that is None."""
    if getattr(field, "comm", 0) is None:
        try:
            field.comm = comm
        except (AttributeError, TypeError):  # a frozen dataclass: as the registry names it
            try:
                object.__setattr__(field, "comm", comm)
            except (AttributeError, TypeError):  # read-only: the field keeps None
                pass


def notify(field: Any, event: str) -> None:
    """Call ``field.commit()`` or ``field.rollback()`` (``event``) if the field has it."""
    hook = getattr(field, event, None)
    if callable(hook):
        hook()


def driving_gamma(field: PIVField, query: PointQuery) -> np.ndarray:
    """The γ a field looks its values up with: per point, or the global value broadcast."""
    if field.drive == "global":
        return np.full(len(query.gamma), float(query.global_gamma))
    if field.drive == "local":
        return np.asarray(query.gamma, dtype=float)
    raise ValueError(f"PIV field {type(field).__name__}: drive must be 'local' or 'global', found {field.drive!r}")


class ProviderError(InputError):
    """A provider answered values the continuum cannot use (NaN, μ outside [0, 3), an
    ill-posed return map); the message names the provider."""


def renamed(exc: Exception, label: str) -> Exception:
    """``exc`` of the same class with ``label`` in front of its message (once)."""
    if str(exc).startswith(label):
        return exc
    try:
        return type(exc)(f"{label}: {exc}")
    except TypeError:  # an exception class with another constructor
        return InputError(f"{label}: {exc}")


def provider_label(field: PIVField) -> str:
    """``"provider 'dem' (dem runs/dem)"``: the registered name and the source, if known."""
    name = getattr(field, "_provider_name", None)
    source = getattr(field, "source", None)
    label = f"provider {name!r}" if name else f"PIV field {type(field).__name__}"
    return label + (f" ({source})" if isinstance(source, str) and source else "")


def answer_problem(field: PIVField, mu: np.ndarray, beta: np.ndarray, stage: int,
                   shear: float | None = None, bulk: float | None = None) -> str | None:
    """What is wrong with a field's answer ``(mu, beta)`` for load step ``stage``, or None
    (:func:`piv_problem` with the field's :func:`provider_label`)."""
    return piv_problem(provider_label(field), mu, beta, stage, shear, bulk)


def piv_problem(label: str, mu: np.ndarray, beta: np.ndarray, stage: int,
                shear: float | None = None, bulk: float | None = None) -> str | None:
    """What is wrong with the answer ``(mu, beta)`` of the provider ``label`` for load step
    ``stage``, or None.

    μ and β must be finite, 0 ≤ μ < 3 (the Drucker–Prager cone yields in triaxial compression
    at q_f = 3μσ_c/(3 − μ)), and, with the moduli ``shear`` G and ``bulk`` K (Pa) given,
    3G + Kμβ > 0 (the denominator of the cone return map).
    """
    n = len(mu)
    for name, values in (("mu", mu), ("beta", beta)):
        bad = ~np.isfinite(values)
        if bad.any():
            kind = "NaN" if np.isnan(values[bad]).any() else "infinite"
            return (f"{label} answered {kind} {name} at {int(bad.sum())} of {n} points at load "
                    f"step {stage} (undefined PIVs, e.g. a single recorded stage has no increment)")
    out = (mu < 0) | (mu >= 3)
    if out.any():
        i = int(np.flatnonzero(out)[0])
        return (f"{label} answered mu = {mu[i]:.6g} at load step {stage} ({int(out.sum())} of {n} "
                "points): mu must lie in [0, 3) for the Drucker-Prager cone to yield in triaxial "
                "compression (q_f = 3 mu sigma_c / (3 - mu))")
    if shear is not None and bulk is not None:
        ill = 3.0 * shear + bulk * mu * beta <= 0
        if ill.any():
            i = int(np.flatnonzero(ill)[0])
            return (f"{label} answered mu = {mu[i]:.6g}, beta = {beta[i]:.6g} at load step {stage}: "
                    f"the return map needs 3G + K mu beta > 0 (G = {shear:g} Pa, K = {bulk:g} Pa)")
    return None
