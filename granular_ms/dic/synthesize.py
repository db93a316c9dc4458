"""Manufactured DIC data sets: a triaxial cylinder with a planar dilatant shear band.

The test bed of the DIC analysis, not a stand-in for real data: the analysis reads the files
it writes exactly as it reads an experiment (spam TSV fields, a load curve, ``dic.json``) and
never sees the answer, which goes to ``truth.json`` for the tests.

The manufactured test (tension positive, z axial, SI units):

1. **elastic stages** (``elastic_stages``): homogeneous triaxial compression at constant
   confining pressure, Young's modulus E and Poisson's ratio ν: Δε_a = −ε_y/n per stage up to
   ε_y = q_y/E, Δε_r = −ν Δε_a; q = E |ε_a|. q_y is the deviator at which −q/p = μ_cv.
2. **homogeneous plastic stages** (``hardening_stages``): Δε_a = ``hardening_increment`` per
   stage. β(γ_p) is the prescribed dilatancy curve, γ_p the accumulated Δε_s since the onset
   of plasticity (the end of the elastic stages). The increment is the elastic strain of the
   stress increment Δq plus a plastic strain Δλ (3s/(2q) + β δ/3) (the model's flow rule)
   with β the curve's value at mid-increment; q at the end of the stage is the homogeneous flow
   stress q = 3μσ_c/(3 − μ) of that increment's μ = μ_cv + β (the stress of a perfectly
   plastic increment lies on the cone of its μ, Eq. 2.16); the last one is the peak stage.
3. **localised stages** (``band_stages``): all further plastic deformation in a planar band of
   thickness t, normal n (dip ``band_dip`` of the plane from horizontal, dip direction
   ``band_azimuth`` from x), through the specimen centre. The block above slides by
   J = Δg m + Δn n (m the down-dip direction in the plane), the block below stays, and the
   displacement varies linearly across the band, so the band's plastic strain is uniform with
   Δε_s = ``band_increment`` and Δε_v/Δε_s = β at mid-increment; the last stage is at critical state
   (β = 0, isochoric shearing). The whole specimen also takes the elastic strain of the
   stress increment: the blocks unload elastically as q falls.

The load q after a localised stage is, with ``band_load="slab"`` (default), the q at which the
band flows (:func:`granular_ms.dic.slab.slab_q`: limit analysis of a weak slab of μ = μ_cv + β
and dilatancy β of the increment, at the band's dip, the blocks rigid), which is what a
Drucker–Prager model with
these PIVs can carry; ``band_load="homogeneous"`` takes the homogeneous flow stress of the
band's μ instead, which such a band cannot soften down to (docs/dic-calibration.md). Records
between the stages: ``records_per_stage`` per stage interval (linear in the elastic part,
monotone cubic after the onset).

The DIC grid is a regular grid of nodes ``spacing`` voxels apart over an image wider than the
specimen. Nodes outside the specimen have returnStatus −5 (outside the mask); ``bad_nodes``
random nodes inside have a failed status (1, −1, −2, −3, some with NaN displacements); nodes
within half a spacing of the membrane or the platens carry spurious displacements (DIC windows
overlapping the boundary) with a good status; every good node gets Gaussian noise of
``noise`` voxels per component and file. The files are written as spam-ldic TSV (voxels, Z Y X
order), incremental (default) or total.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from granular_ms.atomic import atomic_write
from granular_ms.dic.dataset import DESCRIPTION, LOAD_CURVE, STAGE_PREFIX
from granular_ms.dic.errors import DicError
from granular_ms.dic import plastic as plastic_mod
from granular_ms.dic import slab
from granular_ms.dic.readers import loadcurve
from granular_ms.tensors import deviatoric_strain

log = logging.getLogger(__name__)

TRUTH = "truth.json"
#: How the load of a localised stage is made: the band's slab limit or the homogeneous q.
BAND_LOADS = ("slab", "homogeneous")
#: Header of a current spam-ldic TSV, as spam writes it.
SPAM_LDIC_HEADER = ("NodeNumber", "Zpos", "Ypos", "Xpos", "Fzz", "Fzy", "Fzx", "Zdisp", "Fyz",
                    "Fyy", "Fyx", "Ydisp", "Fxz", "Fxy", "Fxx", "Xdisp", "pixelSearchCC",
                    "returnStatus", "error", "deltaPhiNorm", "iterations")


@dataclass(frozen=True)
class Spec:
    """Parameters of a manufactured data set (lengths m, stresses Pa, strains tension positive)."""

    diameter: float = 0.011
    height: float = 0.022
    voxel_size: float = 20e-6
    spacing: int = 50                     # node spacing, voxels
    confining: float = 100e3
    young: float = 60e6
    poisson: float = 0.3
    mu_cv: float = 1.2
    elastic_stages: int = 2
    hardening_stages: int = 3
    hardening_increment: float = -0.01    # Δε_a per homogeneous plastic stage
    band_stages: int = 5
    band_increment: float = 0.05          # Δε_s in the band per localised stage
    band_dip: float = 62.0                # degrees, plane from horizontal
    band_azimuth: float = 0.0             # degrees, dip direction from x
    band_thickness: float = 0.003
    # β rises to its peak, then falls to below 0.1 as the band forms: a band at 62° with
    # μ_cv = 1.2 flows below the peak q only for β below about 0.1 (granular_ms.dic.slab)
    beta_gamma: tuple = (0.0, 0.03, 0.045, 0.06, 0.11, 0.16, 0.26)
    beta_values: tuple = (0.0, 0.5, 0.15, 0.09, 0.05, 0.02, 0.0)
    noise: float = 0.02                   # voxels, per component and file
    bad_nodes: int = 12
    spurious: float = 2.0                 # voxels, amplitude of the boundary garbage
    records_per_stage: int = 10
    band_load: str = "slab"
    displacements: str = "incremental"
    seed: int = 0

    def __post_init__(self):
        checks = [
            (self.diameter > 0 and self.height > 0, "diameter and height must be > 0"),
            (self.voxel_size > 0, "voxel_size must be > 0"),
            (int(self.spacing) == self.spacing and self.spacing >= 2, "spacing must be an integer >= 2 voxels"),
            (self.young > 0 and -1 < self.poisson < 0.5, "need young > 0 and -1 < poisson < 0.5"),
            (0 < self.mu_cv < 3, "mu_cv must lie in (0, 3)"),
            (self.elastic_stages >= 1, "elastic_stages must be >= 1"),
            (self.hardening_stages >= 1, "hardening_stages must be >= 1"),
            (self.band_stages >= 2, "band_stages must be >= 2 (the last is at critical state)"),
            (self.hardening_increment < 0, "hardening_increment is an axial strain increment, < 0 in compression"),
            (self.band_increment > 0, "band_increment must be > 0"),
            (0 < self.band_dip < 90, "band_dip must lie in (0, 90) degrees"),
            (self.band_thickness > 0, "band_thickness must be > 0"),
            (len(self.beta_gamma) == len(self.beta_values) >= 2, "beta_gamma and beta_values need equal lengths >= 2"),
            (bool(np.all(np.diff(self.beta_gamma) > 0)), "beta_gamma must increase"),
            (float(np.max(np.abs(self.beta_values))) < 1.5, "|beta| must stay below 1.5"),
            (self.noise >= 0 and self.bad_nodes >= 0 and self.spurious >= 0, "noise, bad_nodes, spurious must be >= 0"),
            (self.records_per_stage >= 1, "records_per_stage must be >= 1"),
            (self.displacements in ("incremental", "total"), "displacements must be 'incremental' or 'total'"),
            (self.band_load in BAND_LOADS, f"band_load must be one of {BAND_LOADS}"),
        ]
        for ok, message in checks:
            if not ok:
                raise DicError(f"synthesize: {message}")

    def beta(self, gamma: float) -> float:
        """The prescribed dilatancy β(γ_p) (linear in the table, held at the ends); γ_p is the
        accumulated deviatoric strain since the onset of plasticity."""
        return float(np.interp(gamma, self.beta_gamma, self.beta_values))

    def q_of_mu(self, mu: float) -> float:
        """Deviator at friction μ in a triaxial test at confining σ_c: 3μσ_c/(3 − μ)."""
        return float(slab.homogeneous_q(mu, self.confining))

    @property
    def shear(self) -> float:
        """G = E/(2(1 + ν)), Pa."""
        return self.young / (2.0 * (1.0 + self.poisson))

    @property
    def bulk(self) -> float:
        """K = E/(3(1 − 2ν)), Pa."""
        return self.young / (3.0 * (1.0 - 2.0 * self.poisson))


@dataclass
class _Stage:
    kind: str
    strain: np.ndarray | None = None      # homogeneous increment (3, 3), elastic part included
    jump: np.ndarray | None = None        # band: displacement of the upper block (3,)
    beta: float = 0.0                     # PIV truth (plastic dilatancy)
    beta_kinematic: float = 0.0           # Δε_v/Δε_s of the total increment (band: of the band)
    d_gamma: float = 0.0
    gamma: float = 0.0                    # accumulated γ of the band material at the end
    d_axial: float = 0.0
    q: float = 0.0
    q_homogeneous: float = 0.0            # homogeneous flow stress of μ_cv + β
    q_slab: float = float("inf")          # slab limit of the band (localised stages)


#: Direction 3s/(2q) of triaxial compression (tension positive, z axial).
_COMPRESSION = np.diag([0.5, 0.5, -1.0])


def _hardening(spec: Spec, a: float, beta: float, q: float, q_from: float) -> tuple[np.ndarray, float]:
    """Homogeneous increment of axial strain ``a``: elastic for q_from → q, plastic at β."""
    dq = q - q_from
    elastic = plastic_mod.elastic_increment(dq, -dq / 3.0, spec.shear, spec.bulk)
    d_lambda = (a - elastic[2, 2]) / (beta / 3.0 - 1.0)
    if not d_lambda > 0:
        raise DicError(f"synthesize: a homogeneous plastic stage of axial strain {a:g} is too "
                       f"small for the stress increment {dq:.4g} Pa (elastic axial strain "
                       f"{elastic[2, 2]:.4g}); raise |hardening_increment|")
    inc = elastic + d_lambda * (_COMPRESSION + beta / 3.0 * np.eye(3))
    return inc, float(deviatoric_strain(inc))


def plan(spec: Spec) -> tuple[list[_Stage], dict]:
    """The kinematics of every stage and the band geometry (nothing random here)."""
    alpha, phi = np.radians(spec.band_dip), np.radians(spec.band_azimuth)
    normal = np.array([np.sin(alpha) * np.cos(phi), np.sin(alpha) * np.sin(phi), np.cos(alpha)])
    down_dip = np.array([np.cos(alpha) * np.cos(phi), np.cos(alpha) * np.sin(phi), -np.sin(alpha)])
    stages: list[_Stage] = []
    q_y = spec.q_of_mu(spec.mu_cv)
    eps_y = q_y / spec.young
    gamma = 0.0
    nu = spec.poisson
    ea = 0.0
    for _ in range(spec.elastic_stages):
        a = -eps_y / spec.elastic_stages
        inc = np.diag([-nu * a, -nu * a, a])
        dg = 2.0 / 3.0 * (1 + nu) * abs(a)
        gamma += dg
        ea += a
        stages.append(_Stage("elastic", strain=inc, beta=0.0,
                             beta_kinematic=float(np.trace(inc)) / dg, d_gamma=dg, gamma=gamma,
                             d_axial=a, q=spec.young * abs(ea), q_homogeneous=spec.young * abs(ea)))
    q_prev = stages[-1].q
    gamma_y = gamma  # β(γ) is prescribed from the onset of plasticity on

    def beta_at(g: float) -> float:
        return spec.beta(g - gamma_y)

    for _ in range(spec.hardening_stages):
        a = spec.hardening_increment
        beta, q = beta_at(gamma), q_prev
        for _ in range(100):  # β at mid-increment, and q its flow stress: a fixed point
            inc, dg = _hardening(spec, a, beta, q, q_prev)
            beta_new = beta_at(gamma + 0.5 * dg)
            q_new = spec.q_of_mu(spec.mu_cv + beta_new)
            if abs(beta_new - beta) < 1e-14 and abs(q_new - q) < 1e-8:
                break
            beta, q = beta_new, q_new
        inc, dg = _hardening(spec, a, beta, q, q_prev)
        gamma += dg
        stages.append(_Stage("homogeneous", strain=inc, beta=beta,
                             beta_kinematic=float(np.trace(inc)) / dg, d_gamma=dg, gamma=gamma,
                             d_axial=a, q=q, q_homogeneous=q))
        q_prev = q
    t = spec.band_thickness
    for k in range(spec.band_stages):
        des = spec.band_increment
        critical = k == spec.band_stages - 1
        beta = 0.0 if critical else beta_at(gamma + 0.5 * des)
        q_hom = float(spec.q_of_mu(spec.mu_cv + beta))
        q_slab = float(slab.slab_q(spec.mu_cv + beta, beta, spec.band_dip, spec.confining))
        q = q_slab if spec.band_load == "slab" else q_hom
        dq = q - q_prev
        elastic = plastic_mod.elastic_increment(dq, -dq / 3.0, spec.shear, spec.bulk)
        dn = beta * des * t
        dg = t * des * np.sqrt(3.0 * (1.0 - 4.0 * beta**2 / 9.0))
        jump = dg * down_dip + dn * normal
        band_inc = elastic + 0.5 * (np.outer(jump, normal) + np.outer(normal, jump)) / t
        d_gamma = float(deviatoric_strain(band_inc))
        gamma += d_gamma
        stages.append(_Stage("critical" if critical else "band", strain=elastic, jump=jump,
                             beta=beta, beta_kinematic=float(np.trace(band_inc)) / d_gamma,
                             d_gamma=d_gamma, gamma=gamma,
                             d_axial=float(jump[2]) / spec.height + float(elastic[2, 2]), q=q,
                             q_homogeneous=q_hom, q_slab=q_slab))
        q_prev = q
    peak = spec.elastic_stages + spec.hardening_stages
    qs = [s.q for s in stages]
    if int(np.argmax(qs)) + 1 != peak:
        k = int(np.argmax(qs)) + 1
        raise DicError(f"synthesize: with this beta curve the largest q is at stage {k} "
                       f"({qs[k - 1]:.4g} Pa, beta {stages[k - 1].beta:.3g}), not at the last "
                       f"homogeneous stage {peak} ({qs[peak - 1]:.4g} Pa); a band at a dip of "
                       f"{spec.band_dip:g} degrees flows only below the peak when its beta is "
                       "small enough (see granular_ms.dic.slab), so beta must fall after the peak")
    geometry = {"normal": normal, "down_dip": down_dip, "thickness": t}
    return stages, geometry


class _Field:
    """The displacement increment of each stage as a function of position (m)."""

    def __init__(self, spec: Spec, stages: list[_Stage], geometry: dict, base: np.ndarray,
                 centre: np.ndarray):
        self.spec, self.stages, self.geometry = spec, stages, geometry
        self.base, self.centre = base, centre

    def increment(self, k: int, x: np.ndarray) -> np.ndarray:
        st = self.stages[k - 1]
        du = (x - self.base) @ st.strain.T
        if st.jump is None:
            return du
        t = self.geometry["thickness"]
        xi = (x - self.centre) @ self.geometry["normal"]
        ramp = np.clip((xi + 0.5 * t) / t, 0.0, 1.0)
        return du + ramp[:, None] * st.jump[None, :]

    def gradient(self, k: int, x: np.ndarray) -> np.ndarray:
        """∂(Δu)_i/∂x_j by central differences, ``(n, 3, 3)``."""
        h = 1e-3 * self.spec.spacing * self.spec.voxel_size
        g = np.empty((x.shape[0], 3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            g[:, :, j] = (self.increment(k, x + e) - self.increment(k, x - e)) / (2 * h)
        return g


def write_spam_tsv(path: Path, node_zyx_vox: np.ndarray, disp_zyx_vox: np.ndarray,
                   grad_zyx: np.ndarray, status: np.ndarray, cc: np.ndarray, error: np.ndarray,
                   delta: np.ndarray, iterations: np.ndarray) -> Path:
    """A spam-ldic TSV (the header of :data:`SPAM_LDIC_HEADER`, values as spam formats them)."""
    n = node_zyx_vox.shape[0]
    f = np.eye(3)[None] + grad_zyx
    cols = [np.arange(n), node_zyx_vox[:, 0], node_zyx_vox[:, 1], node_zyx_vox[:, 2]]
    for i in range(3):
        cols += [f[:, i, 0], f[:, i, 1], f[:, i, 2], disp_zyx_vox[:, i]]
    cols += [cc, status, error, delta, iterations]
    table = np.column_stack(cols)
    return atomic_write(path, lambda fh: np.savetxt(fh, table, fmt="%.7f", delimiter="\t",
                                                    header="\t".join(SPAM_LDIC_HEADER),
                                                    comments=""), text=True)


def synthesize(out_dir: str | Path, spec: Spec = Spec(), *, overwrite: bool = False) -> dict:
    """Write a manufactured data set into ``out_dir``; returns the truth (also in truth.json).

    A directory that already holds stage files is refused unless ``overwrite`` (then its old
    stage files are removed first, so that no stale stage joins the new data set).
    """
    out = Path(out_dir)
    old = sorted(out.glob(f"{STAGE_PREFIX}*")) if out.is_dir() else []
    if old and not overwrite:
        raise DicError(f"synthesize: {out} already holds stage files ({old[0].name}, ...); "
                       "choose an empty directory or overwrite")
    for path in old:
        path.unlink()
    rng = np.random.default_rng(spec.seed)
    stages, geometry = plan(spec)
    vs, s = spec.voxel_size, int(spec.spacing)
    radius_v, height_v = 0.5 * spec.diameter / vs, spec.height / vs
    # image frame (voxels): the grid overhangs the specimen by about 1.5 spacings everywhere;
    # the specimen is placed off the node lattice on purpose
    n_xy = int(np.ceil((2 * radius_v + 3 * s) / s)) + 1
    n_z = int(np.ceil((height_v + 3 * s) / s)) + 1
    start = 2 * s
    axis_v = np.array([start + 0.5 * (n_xy - 1) * s + 0.3 * s, start + 0.5 * (n_xy - 1) * s - 0.2 * s])
    z_bottom_v = start + 0.5 * ((n_z - 1) * s - height_v) + 0.15 * s
    xs = start + s * np.arange(n_xy)
    zs = start + s * np.arange(n_z)
    # spam order: Z slowest, then Y, then X
    zz, yy, xx = np.meshgrid(zs, xs, xs, indexing="ij")
    nodes_zyx = np.column_stack([zz.ravel(), yy.ravel(), xx.ravel()]).astype(float)
    nodes = nodes_zyx[:, ::-1] * vs  # x, y, z in m
    centre_xy = axis_v * vs
    z_bottom, z_top = z_bottom_v * vs, (z_bottom_v + height_v) * vs
    r = np.hypot(nodes[:, 0] - centre_xy[0], nodes[:, 1] - centre_xy[1])
    dist = np.minimum.reduce([0.5 * spec.diameter - r, nodes[:, 2] - z_bottom, z_top - nodes[:, 2]])
    inside = dist > 0
    spurious = inside & (dist < 0.5 * s * vs)
    interior = np.flatnonzero(dist > 1.5 * s * vs)
    if spec.bad_nodes > interior.size:
        raise DicError(f"synthesize: {spec.bad_nodes} bad nodes asked, only {interior.size} "
                       "interior nodes")
    bad = rng.choice(interior, size=spec.bad_nodes, replace=False)
    base = np.array([centre_xy[0], centre_xy[1], z_bottom])
    centre = np.array([centre_xy[0], centre_xy[1], 0.5 * (z_bottom + z_top)])
    kin = _Field(spec, stages, geometry, base, centre)

    n = nodes.shape[0]
    total = np.zeros((n, 3))
    written = []
    n_st = len(stages)
    for k in range(1, n_st + 1):
        du = kin.increment(k, nodes)
        grad = kin.gradient(k, nodes)
        total = total + du
        field = (total if spec.displacements == "total" else du).copy()
        if spec.displacements == "total":
            grad = sum(kin.gradient(j, nodes) for j in range(1, k + 1))
        field += rng.normal(scale=spec.noise * vs, size=field.shape)
        field[spurious] += rng.uniform(-spec.spurious, spec.spurious, size=(int(spurious.sum()), 3)) * vs
        status = np.full(n, 2.0)
        status[~inside] = -5.0
        field[~inside] = 0.0
        bad_status = rng.choice([1.0, -1.0, -2.0, -3.0], size=bad.size)
        status[bad] = bad_status
        field[bad] = rng.normal(scale=3.0, size=(bad.size, 3)) * vs
        field[bad[bad_status == -1.0]] = np.nan  # diverged: spam writes no displacement
        cc = np.where(inside, rng.uniform(0.9, 0.99, n), 0.0)
        error = np.where(inside, rng.uniform(1.0, 5.0, n), np.inf).round(7)
        error[~np.isfinite(error)] = 0.0
        delta = np.where(status == 2.0, rng.uniform(1e-5, 1e-3, n), 0.0)
        iters = np.where(inside, rng.integers(2, 20, n), 0).astype(float)
        iters[status == 1.0] = 50.0
        # spam order: Z Y X, voxels; F = I + ∇u with rows/columns in z, y, x order
        grad_zyx = grad[:, ::-1, ::-1]
        path = out / f"{STAGE_PREFIX}{k:02d}.tsv"
        write_spam_tsv(path, nodes_zyx, field[:, ::-1] / vs, grad_zyx, status, cc, error, delta,
                       iters)
        written.append(path)

    # load curve: records between the stages, stage rows on them
    ea_st = np.concatenate([[0.0], np.cumsum([st.d_axial for st in stages])])
    q_st = np.concatenate([[0.0], [st.q for st in stages]])
    y = spec.elastic_stages
    m = spec.records_per_stage
    rec_stage, rec_ea, rec_q = [0], [0.0], [0.0]
    from scipy.interpolate import PchipInterpolator

    plastic = PchipInterpolator(-ea_st[y:], q_st[y:])
    for k in range(1, n_st + 1):
        for j in range(1, m + 1):
            e = ea_st[k - 1] + (ea_st[k] - ea_st[k - 1]) * j / m
            rec_ea.append(e)
            rec_q.append(spec.young * abs(e) if k <= y else float(plastic(-e)))
            rec_stage.append(k if j == m else -1)
    rec_q[-1] = q_st[-1]
    loadcurve.write(out / LOAD_CURVE, rec_stage, rec_ea, np.maximum(rec_q, 0.0),
                    comment="manufactured triaxial test (granular-ms dic synthesize)")
    description = {"displacements": spec.displacements, "voxel_size": vs,
                   "confining": spec.confining, "format": "spam",
                   "description": "manufactured DIC data set: triaxial cylinder with a planar "
                                  "dilatant shear band (granular-ms dic synthesize)"}
    atomic_write(out / DESCRIPTION, lambda fh: fh.write(json.dumps(description, indent=2) + "\n"),
                 text=True)
    truth = {
        "spec": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(spec).items()},
        "specimen": {"centre_x": float(centre_xy[0]), "centre_y": float(centre_xy[1]),
                     "radius": 0.5 * spec.diameter, "z_bottom": float(z_bottom),
                     "z_top": float(z_top)},
        "band": {"point": centre.tolist(), "normal": geometry["normal"].tolist(),
                 "down_dip": geometry["down_dip"].tolist(), "thickness": geometry["thickness"]},
        "mu_cv": spec.mu_cv, "young_modulus": spec.young,
        "shear_modulus": spec.young / (2 * (1 + spec.poisson)), "poisson": spec.poisson,
        "onset_q": spec.q_of_mu(spec.mu_cv),
        "peak_stage": spec.elastic_stages + spec.hardening_stages,
        "last_elastic_stage": spec.elastic_stages,
        "critical_stage": n_st,
        "stages": [{"stage": 0, "kind": "initial", "beta": 0.0, "gamma": 0.0,
                    "axial_strain": 0.0, "q": 0.0}]
                  + [{"stage": k, "kind": st.kind, "beta": st.beta,
                      "beta_kinematic": st.beta_kinematic, "d_gamma": st.d_gamma,
                      "gamma": st.gamma, "axial_strain": float(ea_st[k]), "q": float(st.q),
                      "q_homogeneous": float(st.q_homogeneous),
                      "q_slab": float(st.q_slab) if np.isfinite(st.q_slab) else None}
                     for k, st in enumerate(stages, start=1)],
        "nodes": {"total": int(n), "outside": int((~inside).sum()), "bad_inside": int(bad.size),
                  "spurious": int(spurious.sum()), "grid": [n_xy, n_xy, n_z]},
        "files": [p.name for p in written],
    }
    atomic_write(out / TRUTH, lambda fh: fh.write(json.dumps(truth, indent=2) + "\n"), text=True)
    log.info("manufactured data set in %s: %d stages, %d nodes (%d outside, %d bad inside, %d "
             "spurious), peak stage %d", out, n_st, n, truth["nodes"]["outside"], bad.size,
             truth["nodes"]["spurious"], truth["peak_stage"])
    return truth


def band_mask(points: np.ndarray, truth: dict) -> np.ndarray:
    """``(n,)`` true for points inside the manufactured band (from ``truth.json``)."""
    b = truth["band"]
    xi = (np.asarray(points, float) - np.array(b["point"])) @ np.array(b["normal"])
    return np.abs(xi) <= 0.5 * b["thickness"]
