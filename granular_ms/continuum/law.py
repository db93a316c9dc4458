"""The material-law seam: what a constitutive law declares and the one call the solver makes.

A law works on flat arrays of quadrature points (pure numpy, no dolfinx). It declares

- ``state_variables``: its internal variables and their shapes per point, e.g.
  ``{"plastic_strain": (6,)}`` (Mandel 6-vectors are ``(6,)``, scalars ``()``);
- ``tangent_shape``: how it stores the tangent per point, e.g. ``(6, 6)`` for the full Mandel
  matrix ``D[i, j] = ∂σ_i/∂ε_j`` (the default), or a compact layout of its own, in which case it
  also gives :meth:`MaterialLaw.tangent_action`, the UFL product of the stored tangent with a
  strain;
- ``params``: the per-point values it reads from the PIV provider (``"mu"``, ``"beta"``);
- ``output_fields``: the per-point quantities (parameters or state variables) written to the
  fields file next to u, σ, ε_s and γ;

and provides one vectorised call over all points of a rank,

    ``update(state, deps, params) -> (stress, tangent, new_state)``

with ``state`` the committed state (``"stress"`` σ and ``"strain"`` ε, ``(n, 6)`` Mandel, plus
the declared variables), ``deps`` the strain increment from the committed strain ``(n, 6)``
and ``params`` the per-point parameters ``(n,)``. It returns the new stress ``(n, 6)``, the
tangent ``(n, *tangent_shape)`` and the new values of the declared variables; the solver keeps
them when the step is accepted and drops them when it is cut. Constants (moduli, the tangent
kind) live on the law object. A regularised law may also give
:meth:`MaterialLaw.relaxations`, weaker settings in which the solver solves a converged step
again.

The solver (:class:`~granular_ms.continuum.triaxial.TriaxialSolver`) sizes its quadrature
storage and its state from these declarations and never names a law's variables, so a new law
is a new class and no change to the solver.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

#: Shape of the default tangent storage: the full Mandel matrix per point.
FULL_TANGENT = (6, 6)

#: The state entries every law receives (committed stress and total strain, ``(n, 6)`` Mandel).
COMMON_STATE = ("stress", "strain")


class MaterialLaw:
    """Base class of the constitutive laws; see the module documentation for the contract."""

    #: Name used in summaries and messages.
    name: str = "law"
    #: Internal state variables and their per-point shapes.
    state_variables: Mapping[str, tuple[int, ...]] = {}
    #: Per-point shape of the tangent storage.
    tangent_shape: tuple[int, ...] = FULL_TANGENT
    #: Per-point parameters read from the PIV provider's answer.
    params: tuple[str, ...] = ()
    #: Per-point quantities (parameters or state variables) for the fields file.
    output_fields: tuple[str, ...] = ()

    @property
    def tangent_size(self) -> int:
        """Number of scalars of the tangent per point."""
        return int(np.prod(self.tangent_shape, dtype=int))

    def initial_state(self, n: int) -> dict[str, np.ndarray]:
        """The declared variables at ``n`` points before the first step (zeros by default)."""
        return {name: np.zeros((n, *shape)) for name, shape in self.state_variables.items()}

    def bind(self, points: np.ndarray) -> None:
        """Called once by the solver with the coordinates ``(n, 3)`` (m) of the rank's points,
        in the order of every later call, before the first update; a law whose behaviour
        depends on where a point lies (a band) reads them here. Nothing by default."""

    def update(self, state: Mapping[str, np.ndarray], deps: np.ndarray,
               params: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """New stress, tangent and declared variables for the increment ``deps`` (all points)."""
        raise NotImplementedError

    def tangent_action(self, tangent, strain):
        """UFL ``D ε`` for the stored ``tangent`` (a quadrature coefficient of
        :attr:`tangent_size` values) and a UFL Mandel ``strain``; the default reads the full
        matrix, row by row."""
        import ufl

        if tuple(self.tangent_shape) != FULL_TANGENT:
            raise NotImplementedError(f"{type(self).__name__} stores its tangent as {self.tangent_shape}: "
                                      "it must give tangent_action")
        D = ufl.as_matrix([[tangent[6 * i + j] for j in range(6)] for i in range(6)])
        return ufl.dot(D, strain)

    def relaxations(self):
        """Less regularised settings of the law to solve a converged step again with, weakest
        last: a generator that puts the law in each setting in turn and restores the law's
        own when closed. The solver keeps the last setting whose Newton iterations converge
        (:meth:`~granular_ms.continuum.triaxial.TriaxialSolver.run`). None by default."""
        yield from ()

    def problem(self, params: Mapping[str, np.ndarray], label: str, stage: int) -> str | None:
        """What is wrong with the parameters the provider ``label`` answered for load step
        ``stage``, or None. The default refuses non-finite values of the declared parameters."""
        for name in self.params:
            values = np.asarray(params[name])
            bad = ~np.isfinite(values)
            if bad.any():
                return (f"{label} answered non-finite {name} at {int(bad.sum())} of {values.size} "
                        f"points at load step {stage}")
        return None

    def describe(self) -> dict:
        """What a run summary says about the law."""
        return {"name": self.name}


def check_update(law: MaterialLaw, n: int, stress, tangent, new_state) -> None:
    """Raise ``ValueError`` unless an update's output has the declared shapes at ``n`` points."""
    if np.shape(stress) != (n, 6):
        raise ValueError(f"{type(law).__name__}.update: stress of shape {np.shape(stress)}, expected ({n}, 6)")
    if np.shape(tangent) not in ((n, *law.tangent_shape), (n, law.tangent_size)):
        raise ValueError(f"{type(law).__name__}.update: tangent of shape {np.shape(tangent)}, "
                         f"expected ({n}, {', '.join(map(str, law.tangent_shape))})")
    for name, shape in law.state_variables.items():
        if name not in new_state or np.shape(new_state[name]) != (n, *shape):
            found = np.shape(new_state[name]) if name in new_state else "nothing"
            raise ValueError(f"{type(law).__name__}.update: state variable {name!r} of shape {found}, "
                             f"expected {(n, *shape)}")


__all__ = ["COMMON_STATE", "FULL_TANGENT", "MaterialLaw", "check_update"]
