"""The triaxial program: incremental Newton with frozen PIVs on a tagged mesh, under MPI.

Boundary value problem (tension positive, z axial):

- initial stress σ₀ = −σ_c δ (isotropic confinement, in equilibrium with the loads at u = 0);
- lateral surface: traction −σ_c n (constant confining pressure);
- bottom platen u_z = 0, top platen u_z = −ε_a H k / N at step k (axial shortening);
- frictionless platens by default — the three rigid-body modes left (x, y translation and
  rotation about z) are removed by a minimal, statically determinate point constraint on the
  bottom, which carries no reaction — or rough platens (u_x = u_y = 0 on both).

At the start of every step the PIV field gives μ and β at every quadrature point from the
committed state; they stay frozen during the step's Newton iterations, which use the tangent of
the material law. A step whose Newton iterations fail is cut in halves, down to ``max_cuts``
levels, and :class:`ConvergenceError` says so when that is not enough.

The constitutive law is a :class:`~granular_ms.continuum.law.MaterialLaw` (by default
:class:`~granular_ms.continuum.drucker_prager.DruckerPrager` with the closed-form return map):
the solver sizes the quadrature storage and its state from the law's declaration and calls
``law.update`` once per Newton iteration on all points; it never names a law's variables.
The PIV field sees the accepted state in its :class:`~granular_ms.providers.base.PointQuery`
and, if it has them, its ``commit()`` and ``rollback()`` are called when a step is accepted or
cut (:class:`~granular_ms.providers.base.LiveField`).

A Newton iteration reassembles the Jacobian only where the tangent changed since the last
assembly; the iterative linear solvers keep their preconditioner while it still serves
(:class:`~granular_ms.continuum.linear_solver.JacobianSolver`; in a checkpointed run, every
load step starts with a new one, so that a run restarted from a checkpoint,
:mod:`granular_ms.continuum.checkpoint`, solves as the uninterrupted run does) and stop once the linear
residual is well below what the Newton test can see (:data:`LINEAR_FORCING`) or, after a
step's first iteration, small against the iteration's residual (:data:`QUADRATIC_FORCING`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc

import dolfinx
from granular_ms import tensors
from granular_ms.continuum import compat, linear_solver
from granular_ms.continuum.drucker_prager import DruckerPrager
from granular_ms.continuum.law import MaterialLaw, check_update
from granular_ms.continuum.meshes import BOTTOM, LATERAL, TOP
from granular_ms.continuum.quadrature import MaterialPoints, mandel_strain
from granular_ms.errors import ComputationError, GranularMSError
from granular_ms.providers.base import (PIV_NAMES, PIVField, PointQuery, ProviderError, give_comm,
                                       notify, provider_label, renamed)
from granular_ms.settings import PLATENS, Loading, Material, SolverOptions

logger = logging.getLogger(__name__)


class ConvergenceError(ComputationError):
    """Newton failed even after the allowed number of step cuts."""


@dataclass
class StepRecord:
    """Volume averages over all integration points after a step (tension positive, SI)."""

    step: int
    eps_a: float
    eps_v: float
    eps_s: float
    p: float
    q: float
    reaction: float
    newton_iterations: int = 0
    cuts: int = 0
    residuals: list = field(default_factory=list)


CURVE_COLUMNS = ("step", "eps_a", "eps_v", "eps_s", "p", "q", "reaction")


#: The iterative linear solve of a Newton iteration is asked for a relative reduction of
#: LINEAR_FORCING × (Newton tolerance / the iteration's residual), at most 0.1 and never below
#: the solver's own rtol: it stops about a hundred times below what the Newton test can see,
#: instead of ten orders of magnitude below the iteration's residual. A step's first iteration
#: is always solved so (a step that stays elastic then converges in that one iteration).
LINEAR_FORCING = 0.01

#: After a step's first iteration, the linear solve may also stop at a relative reduction of
#: QUADRATIC_FORCING × (the iteration's residual / the reference force): an inexact Newton
#: iteration whose linear error shrinks with the residual keeps Newton's quadratic convergence
#: (Dembo, Eisenstat & Steihaug 1982). Measured on the GAMG benchmark: the second and third
#: iterations of a plastic step need 3–5 digits instead of 8–10, with the same Newton
#: iterations per step.
QUADRATIC_FORCING = 0.1


class TriaxialSolver:
    """Triaxial test of a sample of a material law with PIVs from ``field``.

    Args:
        tagged: mesh with facet tags BOTTOM, TOP and LATERAL (see :mod:`granular_ms.continuum.meshes`).
        material, loading, options: see :mod:`granular_ms.settings`.
        piv_field: the :class:`~granular_ms.providers.base.PIVField` giving μ, β per point.
        law: the :class:`~granular_ms.continuum.law.MaterialLaw`; default Drucker–Prager with
            the moduli of ``material`` and the tangent of ``options``.

    State: ``state`` holds the committed ``"stress"`` and ``"strain"`` (``(n, 6)`` Mandel) and
    the law's variables; ``params`` the provider's μ, β of the current step; ``gamma`` the
    accumulated deviatoric strain per point and ``global_gamma`` the sample's.
    """

    def __init__(self, tagged, material: Material, loading: Loading, piv_field: PIVField,
                 options: SolverOptions = SolverOptions(), law: MaterialLaw | None = None):
        self.mesh = mesh = tagged.mesh
        self.facet_tags = tagged.facet_tags
        self.material, self.loading, self.field, self.options = material, loading, piv_field, options
        self.law = law if law is not None else DruckerPrager.from_settings(material, options)
        self.comm = mesh.comm
        give_comm(piv_field, self.comm)
        cell = compat.cell_name(mesh)
        degree = options.displacement_degree or (2 if cell == "tetrahedron" else 1)
        self.degree = degree
        self.V = compat.vector_space(mesh, degree)
        # exact for the stiffness of undistorted elements; 2×2×2 Gauss points on hexahedra
        self.points = MaterialPoints(mesh, max(2, 2 * (degree - 1)), self.law.tangent_size)
        self.num_dofs = self.V.dofmap.index_map.size_global * self.V.dofmap.index_map_bs
        self.law.bind(self.points.points)

        n = self.points.n
        sc = loading.confining
        self.state = {"stress": np.tile(-sc * tensors.IDENTITY_MANDEL, (n, 1)),  # committed stress
                      "strain": np.zeros((n, 6)),  # committed total strain
                      **self.law.initial_state(n)}
        self.gamma = np.zeros(n)  # accumulated deviatoric strain Σ Δε_s
        self.queried_strain = np.zeros((n, 6))  # accepted strain at the last PIV query
        self.params = {name: np.zeros(n) for name in PIV_NAMES}
        self.global_gamma = 0.0
        self._bounds = self.points.bounds()
        self.height = float(self._bounds[1, 2] - self._bounds[0, 2])

        self.u = dolfinx.fem.Function(self.V, name="u")
        self.u_committed = self.u.x.array.copy()
        self.du = dolfinx.fem.Function(self.V)
        self._build_forms()
        self._build_bcs()
        self.A = compat.create_matrix(self.J)
        self.b = compat.create_vector(self.R)
        self.ksp, self.linear_solver_name = linear_solver.create(self.A, self.V, options.linear)
        self.linear = linear_solver.JacobianSolver(self.ksp, self.A, self.linear_solver_name)
        self._assembled = None  # (matrix state, tangent) of the last assembly of self.A

        self.f_ref = self._reference_force()
        self.points.set_stress(self.sigma)
        self.records: list[StepRecord] = []

    # ------------------------------------------------------------------ state
    @property
    def sigma(self) -> np.ndarray:
        """Committed stress ``(n, 6)`` Mandel, Pa."""
        return self.state["stress"]

    @property
    def eps(self) -> np.ndarray:
        """Committed total strain ``(n, 6)`` Mandel."""
        return self.state["strain"]

    @property
    def mu(self) -> np.ndarray:
        """Friction μ of the current step per point (the provider's answer)."""
        return self.params["mu"]

    @property
    def beta(self) -> np.ndarray:
        """Dilatancy β of the current step per point (the provider's answer)."""
        return self.params["beta"]

    def point_fields(self) -> dict[str, np.ndarray]:
        """Per-point quantities of the fields file: ε_s, γ, then the law's output fields."""
        fields = {"eps_s": tensors.deviatoric_strain(self.eps), "gamma": self.gamma}
        for name in self.law.output_fields:
            fields[name] = self.params[name] if name in self.params else self.state[name]
        return fields

    # ------------------------------------------------------------------ set-up
    def _build_forms(self):
        v, w = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        dx = self.points.dx
        ds = ufl.Measure("ds", domain=self.mesh, subdomain_data=self.facet_tags)
        n = ufl.FacetNormal(self.mesh)
        self.confining = dolfinx.fem.Constant(self.mesh, PETSc.ScalarType(self.loading.confining))
        self.f_ext_form = -self.confining * ufl.dot(n, v) * ds(LATERAL)
        internal = ufl.dot(self.points.stress, mandel_strain(v)) * dx
        self.R = compat.form(internal - self.f_ext_form)
        self.J = compat.form(
            ufl.dot(self.law.tangent_action(self.points.tangent, mandel_strain(w)), mandel_strain(v)) * dx)

    def _facets(self, tag):
        return self.facet_tags.find(tag)

    def _build_bcs(self):
        mesh, V = self.mesh, self.V
        fdim = mesh.topology.dim - 1
        mesh.topology.create_connectivity(fdim, mesh.topology.dim)
        zero = PETSc.ScalarType(0.0)
        self.top_uz = dolfinx.fem.Constant(mesh, zero)
        bottom_z = dolfinx.fem.locate_dofs_topological(V.sub(2), fdim, self._facets(BOTTOM))
        self.top_z_dofs = dolfinx.fem.locate_dofs_topological(V.sub(2), fdim, self._facets(TOP))
        bcs = [dolfinx.fem.dirichletbc(zero, bottom_z, V.sub(2)),
               dolfinx.fem.dirichletbc(self.top_uz, self.top_z_dofs, V.sub(2))]
        if self.loading.platens == "rough":
            for tag in (BOTTOM, TOP):
                for comp in (0, 1):
                    dofs = dolfinx.fem.locate_dofs_topological(V.sub(comp), fdim, self._facets(tag))
                    bcs.append(dolfinx.fem.dirichletbc(zero, dofs, V.sub(comp)))
        else:
            bcs.extend(self._minimal_constraint())
        self.bcs = bcs
        # unit virtual displacement of the top platen: its virtual work is the platen force
        self.w_top = dolfinx.fem.Function(V)
        self.w_top.x.array[self.top_z_dofs] = 1.0
        self.w_top_vec = compat.petsc_vector(self.w_top)

    def _minimal_constraint(self):
        """u_x = u_y = 0 at bottom vertex A (nearest the axis), u_x = 0 at bottom vertex B.

        B is the bottom vertex farthest from A in y, so the three constraints remove exactly
        the x, y translations and the rotation about z (which moves B in x). The loads are
        self-equilibrated, so this isostatic support carries no reaction: it fixes the rigid
        motion and leaves the deformation untouched, on any mesh.
        """
        mesh, V, comm = self.mesh, self.V, self.comm
        zmin = self._bounds[0, 2]
        tol = 1e-9 * self.height
        verts = dolfinx.mesh.locate_entities_boundary(mesh, 0, lambda p: np.isclose(p[2], zmin, atol=tol))
        vx = dolfinx.mesh.compute_midpoints(mesh, 0, verts) if len(verts) else np.zeros((0, 3))
        # ties are broken by the coordinates, so every rank count picks the same vertices
        cands = [(float(r2), tuple(p)) for r2, p in zip(vx[:, 0] ** 2 + vx[:, 1] ** 2, vx)]
        _, a = min(c for part in comm.allgather([min(cands)] if cands else []) for c in part)
        a = np.array(a)
        far = [(float(abs(p[1] - a[1])), tuple(p)) for p in vx]
        best_dy, b = max(c for part in comm.allgather([max(far)] if far else []) for c in part)
        if not best_dy > 0:
            raise RuntimeError("the bottom platen has no two vertices apart in y: cannot fix the rotation about z")
        b = np.array(b)
        mesh.topology.create_connectivity(0, mesh.topology.dim)
        zero = PETSc.ScalarType(0.0)
        bcs = []
        for point, comps in ((a, (0, 1)), (b, (0,))):
            at = verts[np.all(np.abs(vx - point) <= tol, axis=1)] if len(vx) else verts
            for comp in comps:
                dofs = dolfinx.fem.locate_dofs_topological(V.sub(comp), 0, at)
                bcs.append(dolfinx.fem.dirichletbc(zero, dofs, V.sub(comp)))
        return bcs

    def _reference_force(self) -> float:
        f = compat.create_vector(compat.form(self.f_ext_form))
        compat.assemble_vector_into(f, compat.form(self.f_ext_form))
        f.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        ref = f.norm()
        f.destroy()
        if ref == 0.0:  # unconfined: the force of a small elastic strain on the sample
            ref = self.material.shear_modulus * 1e-4 * self.height**2
        return ref

    # ------------------------------------------------------------------ one Newton solve
    def _update(self, eps):
        """The law at every point for the strain ``eps``: (stress, tangent, new state)."""
        stress, tangent, new_state = self.law.update(self.state, eps - self.eps, self.params)
        check_update(self.law, self.points.n, stress, tangent, new_state)
        return stress, tangent, new_state

    def _assemble_jacobian(self, tangent) -> None:
        """Assemble the Jacobian, unless ``self.A`` still holds what was assembled from this
        very tangent on every rank (then the matrix, and the preconditioner or factorisation
        set up for it, are kept as they are: the solve is the same, bit for bit)."""
        same = (self._assembled is not None and self.A.stateGet() == self._assembled[0]
                and np.array_equal(tangent, self._assembled[1]))
        if self.comm.allreduce(same, op=MPI.LAND):
            return
        compat.assemble_matrix_into(self.A, self.J, self.bcs)
        self._assembled = (self.A.stateGet(), np.array(tangent, dtype=float, copy=True))

    def _fresh_linear_solver(self) -> None:
        """In a checkpointed run, an iterative solver starts each load step with a new
        preconditioner, in a new KSP: a kept one, or the state a preconditioner set-up leaves
        in the KSP (with Debian 13's PETSc, GAMG set up on the same matrix twice in one KSP
        solved differently), would make the step's solves depend on the run's history, which
        a restart does not reproduce. A direct solver keeps its factorisation (the same matrix
        factorises alike). A run without checkpoints keeps its preconditioner across steps
        while it serves (a set-up saved per step)."""
        old = self.linear
        if not old.iterative:
            return
        old.destroy()
        self.ksp.destroy()
        self.ksp, _ = linear_solver.create(self.A, self.V, self.options.linear)
        self.linear = linear_solver.JacobianSolver(self.ksp, self.A, self.linear_solver_name)
        for count in ("setups", "reuses", "failed_trials", "iterations"):  # counted over the run
            setattr(self.linear, count, getattr(old, count))

    def _linear_rtol(self, norm: float, first: bool) -> float:
        """Relative tolerance of the linear solve for a residual of norm ``norm`` (N): the looser
        of LINEAR_FORCING × the Newton tolerance and, unless ``first`` (the step's first
        iteration), QUADRATIC_FORCING × the relative residual; at most 0.1 (the solver never
        goes tighter than its own rtol)."""
        if norm <= 0:
            return 0.1
        rtol = LINEAR_FORCING * self.options.rtol * self.f_ref / norm
        if not first:
            rtol = max(rtol, QUADRATIC_FORCING * norm / self.f_ref)
        return min(0.1, rtol)

    def _newton(self):
        """Newton iterations for the current platen position. Returns (ok, iterations, residuals, update)."""
        residuals = []
        u_vec = compat.petsc_vector(self.u)
        du_vec = compat.petsc_vector(self.du)
        tol = self.options.rtol * self.f_ref
        for it in range(self.options.max_iterations + 1):
            eps = self.points.strain(self.u)
            stress, tangent, new_state = self._update(eps)
            self.points.set_stress(stress)
            self.points.set_tangent(tangent)
            compat.assemble_vector_into(self.b, self.R)
            compat.apply_lifting(self.b, [self.J], [self.bcs], [u_vec], -1.0)
            self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            compat.set_bc(self.b, self.bcs, u_vec, -1.0)
            norm = self.b.norm()
            residuals.append(norm / self.f_ref)
            logger.debug("Newton iteration %d: relative residual %.3e", it, norm / self.f_ref)
            done = (stress, eps, new_state)
            if it > 0 and norm <= tol:
                return True, it, residuals, done
            if not np.isfinite(norm) or it == self.options.max_iterations:
                return False, it, residuals, done
            self._assemble_jacobian(tangent)
            reason = self.linear.solve(self.b, du_vec, self._linear_rtol(norm, first=it == 0))
            if reason < 0:
                logger.debug("linear solver failed: reason %d", reason)
                return False, it, residuals, done
            self.du.x.scatter_forward()
            self.u.x.array[:] -= self.du.x.array
        return False, it, residuals, done  # pragma: no cover

    def _commit(self, stress, eps, new_state):
        deps = eps - self.eps
        self.gamma += tensors.deviatoric_strain(deps)
        self.global_gamma += float(tensors.deviatoric_strain(self.points.average(deps)))
        self.state = {"stress": stress.copy(), "strain": eps.copy(), **new_state}
        self.u_committed = self.u.x.array.copy()
        notify(self.field, "commit")

    def _advance(self, uz_from, uz_to, depth, record: StepRecord):
        self.top_uz.value = uz_to
        ok, its, residuals, done = self._newton()
        record.newton_iterations += its
        record.residuals.append(residuals)
        if ok:
            self._commit(*self._relaxed(done, record))
            return
        self.u.x.array[:] = self.u_committed
        notify(self.field, "rollback")
        if depth >= self.options.max_cuts:
            raise ConvergenceError(
                f"step {record.step}: Newton did not converge for the platen move {uz_from:.6e} -> {uz_to:.6e} m "
                f"after {depth} cuts (last relative residuals {', '.join(f'{r:.2e}' for r in residuals[-4:])}); "
                "try more [loading] steps or a larger [solver] max_iterations"
            )
        record.cuts += 1
        logger.info("step %d: cutting the increment (level %d)", record.step, depth + 1)
        mid = 0.5 * (uz_from + uz_to)
        self._advance(uz_from, mid, depth + 1, record)
        self._advance(mid, uz_to, depth + 1, record)

    def _relaxed(self, done, record: StepRecord):
        """The converged step solved again in each of the law's :meth:`relaxations` in turn,
        from the last converged state: the state of the last that converges (``done`` if none)."""
        settings = self.law.relaxations()
        u_ok = None
        try:
            for setting in settings:
                if u_ok is None:
                    u_ok = self.u.x.array.copy()
                ok, its, residuals, trial = self._newton()
                record.newton_iterations += its
                if not ok:  # back to the kept state, whose stress the reaction is assembled from
                    self.u.x.array[:] = u_ok
                    self.points.set_stress(done[0])
                    logger.debug("step %d: no convergence relaxed to %s; kept the step before", record.step, setting)
                    break
                done, u_ok = trial, self.u.x.array.copy()
                logger.debug("step %d: converged relaxed to %s", record.step, setting)
        finally:
            settings.close()
        return done

    # ------------------------------------------------------------------ outputs of a state
    def reaction(self) -> float:
        """Axial force on the top platen, N, tension positive.

        The virtual work of the residual (internal minus lateral-traction forces) on the unit
        platen mode; the traction term matters where lateral facets touching the platen are
        not vertical (unstructured meshes).
        """
        f = compat.create_vector(self.R)
        compat.assemble_vector_into(f, self.R)
        f.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        value = f.dot(self.w_top_vec)
        f.destroy()
        return float(value)

    def record(self, step: int) -> StepRecord:
        sig = self.points.average(self.sigma)
        eps = self.points.average(self.eps)
        return StepRecord(step, float(eps[2]), float(tensors.volumetric_strain(eps)),
                          float(tensors.deviatoric_strain(eps)), float(tensors.mean_stress(sig)),
                          float(tensors.deviator_stress(sig)), self.reaction())

    def query(self, stage: int) -> PointQuery:
        """The accepted state at the start of load step ``stage`` (copies); its strain increment
        is the accepted strain minus that of the previous query (a whole step, cut or not)."""
        strain = self.eps.copy()
        increment = strain - self.queried_strain
        self.queried_strain = strain.copy()
        return PointQuery(self.points.points, self.points.cell_centres, self.gamma.copy(),
                          self.global_gamma, stage, self._bounds, strain=strain,
                          strain_increment=increment, stress=self.sigma.copy())

    def update_pivs(self, stage: int) -> None:
        try:
            mu, beta = self.field(self.query(stage))
        except GranularMSError as exc:  # the provider's data: say which provider
            raise renamed(exc, provider_label(self.field)) from None
        mu, beta = np.asarray(mu, float), np.asarray(beta, float)
        if mu.shape != (self.points.n,) or beta.shape != (self.points.n,):
            raise ValueError(f"PIV field {type(self.field).__name__} returned shapes {mu.shape}, {beta.shape}; "
                             f"expected ({self.points.n},) each")
        params = dict(zip(PIV_NAMES, (mu, beta)))
        # checked on every rank, agreed on, so that a bad answer on one rank stops them all
        problem = self.law.problem(params, provider_label(self.field), stage)
        problem = next((p for p in self.comm.allgather(problem) if p), None)
        if problem:
            raise ProviderError(problem)
        self.params = params

    # ------------------------------------------------------------------ the program
    def run(self, writer=None, checkpoints=None) -> list[StepRecord]:
        """Run all steps; ``writer`` (optional) gets ``write(solver, step)`` after each one.

        ``checkpoints`` (a :class:`~granular_ms.continuum.checkpoint.Checkpoints`) writes a
        checkpoint after every step and, resuming, starts from the last one: the steps before
        it are not run again (a ``writer`` with ``replay(solver, step)`` then writes their
        fields again)."""
        n_steps = self.loading.steps
        if self.loading.schedule is None:  # (−ε_a H) k / N, as always
            uz = -self.loading.axial_strain * self.height * np.arange(n_steps + 1) / n_steps
        else:
            uz = -self.loading.axial_strains() * self.height
        done = 0 if checkpoints is None else checkpoints.start(self)
        if done == 0:
            self.records = [self.record(0)]
            if writer is not None:
                self.update_pivs(1)
                writer.write(self, 0)
        elif callable(getattr(writer, "replay", None)):
            writer.replay(self, done)
        t0 = time.perf_counter()
        for k in range(done + 1, n_steps + 1):
            if checkpoints is not None:
                self._fresh_linear_solver()  # the step's solves depend on the step alone
            self.update_pivs(k)
            rec = StepRecord(k, 0, 0, 0, 0, 0, 0)
            self._advance(uz[k - 1], uz[k], 0, rec)
            full = self.record(k)
            full.newton_iterations, full.cuts, full.residuals = rec.newton_iterations, rec.cuts, rec.residuals
            self.records.append(full)
            if writer is not None:
                writer.write(self, k)
            if checkpoints is not None:
                checkpoints.save(self, k)
            if self.comm.rank == 0:
                logger.info("step %d/%d: eps_a = %.4e, q = %.4e Pa, p = %.4e Pa, %d Newton iterations%s (%.1f s)",
                            k, n_steps, full.eps_a, full.q, full.p, full.newton_iterations,
                            f", {full.cuts} cuts" if full.cuts else "", time.perf_counter() - t0)
        return self.records

    def close(self):
        self.linear.destroy()
        self.ksp.destroy()
        self.A.destroy()
        self.b.destroy()


def summarise(solver: TriaxialSolver, wall_time: float) -> dict:
    """The ``summary.json`` of a run."""
    recs = solver.records[1:]
    q = [r.q for r in solver.records]
    its = [r.newton_iterations for r in recs]
    return {
        "peak_q": max(q),
        "final_q": q[-1],
        "steps": len(recs),
        "newton_iterations": int(sum(its)),
        "max_newton_iterations": int(max(its)) if its else 0,
        "newton_iterations_per_step": its,
        "step_cuts": int(sum(r.cuts for r in recs)),
        "dofs": int(solver.num_dofs),
        "ranks": solver.comm.size,
        "wall_time_s": wall_time,
        "dolfinx": compat.DOLFINX_VERSION,
        "cell": compat.cell_name(solver.mesh),
        "displacement_degree": solver.degree,
        "quadrature_points": int(solver.comm.allreduce(solver.points.n, op=MPI.SUM)),
        "linear_solver": solver.linear_solver_name,
        "tangent": solver.options.tangent,
        "material": {**asdict(solver.material), "bulk_modulus": solver.material.bulk_modulus},
        "loading": asdict(solver.loading),
    }


# The settings live in granular_ms.settings (no FE stack); they are re-exported here, where
# plug-ins written before the move import them from.
__all__ = ["CURVE_COLUMNS", "PLATENS", "ConvergenceError", "Loading", "Material", "SolverOptions",
           "StepRecord", "TriaxialSolver", "summarise"]
