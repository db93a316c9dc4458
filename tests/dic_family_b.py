"""Family B of manufactured 3D-DIC triaxial experiments: spam-ldic fields with a known answer.

A dense sand cylinder (30 mm × 75 mm) at 200 kPa confining pressure, scanned at 50 µm/voxel
before loading and at 8 stages. The data set is written as a laboratory would hand it over: one
incremental spam-ldic TSV per stage (spam 0.9.1 layout), the load curve recorded at the scans
only, ``dic.json``; ``truth.json`` holds the answers. Conventions: tension positive, SI units,
z axial, p = tr σ/3, q = √(3/2)‖dev σ‖, ε_v = tr ε, ε_s = √(2/3)‖dev ε‖, μ = −q/p,
β = Δε_v^p/Δε_s^p (> 0 dilative).

The material: a nonassociative Drucker–Prager continuum
--------------------------------------------------------
Isotropic elasticity (G = 4 MPa, ν = 0.25, so E = 10 MPa, K = 6.667 MPa); yield
F = q + μ p = 0; plastic potential q + β p, so Δε^p = Δλ (3 s/(2q) + β δ/3), Δε_v^p = β Δλ,
Δε_s^p = Δλ; μ = β + μ_cv with μ_cv = 1.45; (μ, β) frozen within an increment (perfectly
plastic), updated between increments. Every recorded stage is a state such a continuum reaches:

* **Elastic stages 1–2**: q = E (−ε_a) exactly.
* **Homogeneous plastic stages 3–4**: the stress sits on the cone of that increment's μ. With
  p = −σ_c − q/3 in a test at constant confining pressure σ_c, q + μ p = 0 gives
  ``q = 3 μ σ_c / (3 − μ)``. The plastic increment is Δλ (diag(½, ½, −1) + β/3 δ) (the flow
  direction 3s/(2q) of a triaxial compression state is diag(½, ½, −1)).
* **Band stages 5–8**: a planar slab of thickness t = 7.5 mm, dip θ = 62° (angle between the
  band and the horizontal plane), azimuth 30° (the horizontal direction of its dip, from x
  towards y), through the centre of the specimen. The blocks either side move rigidly (apart
  from their elastic strain); the band's plastic strain is a jump strain sym(j ⊗ n) (n the band
  normal, j the jump per unit thickness: a shear along the dip direction plus an opening along n).

Limit analysis of the band
--------------------------
Band frame: n (normal, upward), s (in the band, down the dip, s·e_z = −sin θ), t (strike). The
specimen outside the band carries σ = −σ_c δ − q e_z⊗e_z, so the traction on the band is
σ_nn = −σ_c − q cos²θ, σ_ns = q sin θ cos θ, σ_nt = 0. The band flows with its own (μ_b, β_b):
its plastic strain Δλ_b (3 s_b/(2 q_b) + β_b δ/3) must be a jump strain (the rigid blocks allow
no stretch in the band's plane), so the in-plane components vanish:
3 s_ss/(2 q_b) = 3 s_tt/(2 q_b) = −β_b/3 and s_st = 0, hence s_ss = s_tt = −2β_b q_b/9,
s_nn = 4β_b q_b/9, and from q_b² = (3/2)‖s_b‖², s_ns = k q_b with k = √((1 − 4β_b²/9)/3). The
band's yield q_b = −μ_b p_b and traction continuity (σ_b·n = σ·n) give

    q_b (1/μ_b − 4β_b/9) = σ_c + q cos²θ,        k q_b = q sin θ cos θ,

so the axial load at which the band flows is

    q_band = σ_c / [ sin θ cos θ (1/μ_b − 4β_b/9) / k − cos²θ ],   μ_b = μ_cv + β_b.

The jump per unit thickness is j = Δλ_b (√3 √(1 − 4β_b²/9) s + β_b n): the engineering shear
along the dip direction and the opening along n. For β_b = 0 this is Mohr–Coulomb on the band
with tan φ = μ/√3: a Drucker–Prager band is stronger than the homogeneous triaxial state of the
same μ (the plane-strain strength of a cone fitted to triaxial compression). At θ = 62° and
β_b = 0, q_band = 0.73 MPa against 3μ_cvσ_c/(3 − μ_cv) = 0.56 MPa. The band is therefore the
mechanism only when the material around it is stronger, μ_out > μ_b: here the material outside
hardens diffusely (homogeneous flow, its μ rising) while the band forms (stages 5 and 6, both
mechanisms active at the same load: q = q_hom(μ_out) = the band's limit load), and after the
peak (stages 7, 8) the outside unloads elastically with its μ frozen at the peak value while
the band alone softens: q_band(μ_b, β_b) < q_6 = q_hom(μ_out,6) (checked). The peak, the
outside's last plastic increment, is thus one stage after the band forms, and the outside's β
at the peak is what it keeps after it (the rule of the analysis: β outside frozen at its
peak-stage value).

In stages 5 and 6 the band carries, besides its jump strain, the outside's diffuse plastic
strain (the slab shares the blocks' in-plane stretch). Its total plastic increment E_b =
Δλ_out N_out + sym(j⊗n) must then be one flow-rule increment: Δλ_b = ε_s(E_b),
β_b = tr E_b / Δλ_b, s_b = (2 q_b/3) dev E_b / Δλ_b; with the band's shear j_s chosen, its
opening j_n and q_b follow from σ_nn and σ_ns continuity (solved numerically; for stages 7
and 8, where Δλ_out = 0, that is the closed form above). Elastic strains are those of the
outside (the band's elastic mismatch is neglected, as a rigid-plastic limit analysis does).

What a calibration should find
------------------------------
* G = 4 MPa (E = 10 MPa with ν = 0.25; K = 6.667 MPa), from stages 0–2.
* Elastic stages 1, 2 (the last elastic stage is 2); the first plastic increment is 2 → 3.
* μ_cv = 1.45 (μ − β of every plastic state). The stress ratio at the end of the elastic
  stages is −q/p = 1.40 (stage 2) and the first plastic increment yields at μ = 1.42 (the
  stress of stage 3): the first plastic stage is contractive (β = −0.03), and a Drucker–Prager
  continuum with μ = β + μ_cv yields at μ_cv + β < μ_cv there, so −q/p at the onset lies
  0.03–0.05 below μ_cv. −q/p cannot reach μ_cv before a contractive plastic stage without q
  falling afterwards (q = 3μσ_c/(3 − μ) grows with μ).
* Band forms at stage 5, peak at stage 6 (one stage later), softening after.
* Plastic β: homogeneous −0.03, +0.05, then outside +0.17, +0.26 (stages 3–6, then frozen);
  the band's per stage in ``truth.json``. The total DIC increments hold elastic strain
  (Δp/K < 0 in loading), so the raw Δε_v/Δε_s of the homogeneous stages is far more negative.

The DIC data
------------
Grid nodes every ``spacing`` voxels (default 60 = 3 mm) over a box enclosing the specimen;
bottom platen fixed; file K holds the increment K−1 → K at nodes in the image of scan K−1.
Nodes outside the specimen's mask (the confining fluid, the platens) are −5 (nan, inf); nodes
whose window straddles the membrane and a few in the fluid correlate on the membrane or the
fluid (large random displacements, often status 2, as spam reports them); a few sand nodes
fail (−5 everywhere for poorly textured spots, transient 1, −7, −1). Gaussian noise of 0.015
voxel on the displacements. Run ``python tests/dic_family_b.py OUT_DIR [--seed N]
[--spacing VOXELS]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

# --- the experiment ---------------------------------------------------------------------------
CONFINING = 200e3        # Pa, σ_c (magnitude)
SHEAR_MODULUS = 4.0e6    # Pa
POISSON = 0.25
MU_CV = 1.45
DIAMETER = 0.030         # m
HEIGHT = 0.075           # m
VOXEL_SIZE = 50e-6       # m per voxel
SPACING = 60             # voxels between DIC nodes
BAND_DIP = 62.0          # degrees from the horizontal
BAND_AZIMUTH = 30.0      # degrees, dip direction from x towards y
BAND_THICKNESS = 0.0075  # m
NOISE = 0.015            # voxel, standard deviation of the displacement noise

#: Stress ratio −q/p of the last elastic stage, and stage 1 at half its q.
ELASTIC_END_RATIO = 1.40


@dataclass(frozen=True)
class StagePlan:
    """What happens in the increment ending at one stage.

    kind: "elastic", "homogeneous" (diffuse plastic flow), "band+outside" (band forms while
    the outside still hardens), "band" (outside elastic, all flow in the band).
    beta_out, dlam_out: outside plastic β and Δλ (homogeneous and band+outside stages).
    band_shear: the band's engineering shear increment j_s (band stages).
    q: the load (Pa) of elastic and band stages; homogeneous ones follow from β_out.
    """

    kind: str
    q: float | None = None
    beta_out: float | None = None
    dlam_out: float = 0.0
    band_shear: float = 0.0


def plan() -> list[StagePlan]:
    """Stages 1..8 of the family."""
    q2 = q_homogeneous(ELASTIC_END_RATIO, CONFINING)
    return [
        StagePlan("elastic", q=0.5 * q2),
        StagePlan("elastic", q=q2),
        StagePlan("homogeneous", beta_out=-0.03, dlam_out=0.0003),
        StagePlan("homogeneous", beta_out=0.05, dlam_out=0.0019),
        StagePlan("band+outside", beta_out=0.17, dlam_out=0.0030, band_shear=0.012),
        StagePlan("band+outside", beta_out=0.26, dlam_out=0.0025, band_shear=0.035),
        StagePlan("band", q=760e3, band_shear=0.13),
        StagePlan("band", q=735e3, band_shear=0.16),
    ]


# --- mechanics (pure numpy) ------------------------------------------------------------------
def elastic_moduli(shear: float, poisson: float) -> tuple[float, float]:
    """(E, K) in Pa from G and ν."""
    return 2.0 * shear * (1.0 + poisson), 2.0 * shear * (1.0 + poisson) / (3.0 * (1.0 - 2.0 * poisson))


def q_homogeneous(mu: float, confining: float) -> float:
    """q (Pa) of a homogeneous triaxial state on the cone q + μ p = 0, p = −σ_c − q/3."""
    return 3.0 * mu * confining / (3.0 - mu)


def invariants(eps: np.ndarray) -> tuple[float, float]:
    """(ε_v, ε_s) of a strain tensor: tr ε and √(2/3)‖dev ε‖."""
    ev = float(np.trace(eps))
    dev = eps - ev / 3.0 * np.eye(3)
    return ev, float(math.sqrt(2.0 / 3.0) * np.linalg.norm(dev))


def band_frame(dip_deg: float, azimuth_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, s, t): upward unit normal, down-dip direction in the band, strike (x y z)."""
    th, az = math.radians(dip_deg), math.radians(azimuth_deg)
    h = np.array([math.cos(az), math.sin(az), 0.0])      # horizontal dip direction
    n = math.sin(th) * h + math.cos(th) * np.array([0.0, 0.0, 1.0])
    s = math.cos(th) * h - math.sin(th) * np.array([0.0, 0.0, 1.0])
    return n, s, np.cross(n, s)


def triaxial_flow(beta: float) -> np.ndarray:
    """Flow direction 3s/(2q) + β δ/3 of a triaxial compression state (z axial)."""
    return np.diag([0.5, 0.5, -1.0]) + beta / 3.0 * np.eye(3)


def elastic_strain(dq: float, shear: float, bulk: float) -> np.ndarray:
    """Elastic strain of the stress increment Δσ = −Δq e_z⊗e_z (σ_c constant)."""
    dsig = np.diag([0.0, 0.0, -dq])
    dp = np.trace(dsig) / 3.0
    return (dsig - dp * np.eye(3)) / (2.0 * shear) + dp / (3.0 * bulk) * np.eye(3)


def band_limit_q(mu: float, beta: float, dip_deg: float, confining: float) -> float:
    """Axial load q (Pa) at which a band slab of dip θ flows (closed form, module docstring)."""
    th = math.radians(dip_deg)
    k = math.sqrt((1.0 - 4.0 * beta ** 2 / 9.0) / 3.0)
    denom = math.sin(th) * math.cos(th) * (1.0 / mu - 4.0 * beta / 9.0) / k - math.cos(th) ** 2
    return confining / denom if denom > 0 else math.inf


@dataclass
class BandState:
    """The band's plastic increment in one stage: jump per thickness j (x y z), its plastic
    strain E_b (with the outside's diffuse part), Δλ_b, β_b, μ_b and its stress (Pa)."""

    jump: np.ndarray
    plastic: np.ndarray
    dlam: float
    beta: float
    mu: float
    q: float
    p: float


def solve_band(q: float, shear: float, outside_plastic: np.ndarray, dip_deg: float,
               azimuth_deg: float, confining: float, mu_cv: float) -> BandState:
    """The band's opening and stress for a shear increment ``shear`` at load ``q``.

    Unknown: the opening j_n; q_b follows from σ_ns continuity and the yield with
    μ_b = μ_cv + β_b; σ_nn continuity is the equation solved.
    """
    n, s, _ = band_frame(dip_deg, azimuth_deg)
    th = math.radians(dip_deg)
    sig_nn = -confining - q * math.cos(th) ** 2
    sig_ns = q * math.sin(th) * math.cos(th)

    def state(jn: float) -> tuple[BandState, np.ndarray]:
        jump = shear * s + jn * n
        e_b = outside_plastic + 0.5 * (np.outer(jump, n) + np.outer(n, jump))
        ev, es = invariants(e_b)
        beta = ev / es
        unit = (2.0 / 3.0) * (e_b - ev / 3.0 * np.eye(3)) / es     # s_b / q_b (coaxial flow)
        q_b = sig_ns / float(n @ unit @ s)
        mu = mu_cv + beta
        return BandState(jump, e_b, es, beta, mu, q_b, -q_b / mu), unit

    def residual(jn: float) -> float:
        b, unit = state(jn)
        return b.p + b.q * float(n @ unit @ n) - sig_nn

    jn = brentq(residual, -0.5 * shear, 0.8 * shear, xtol=1e-16, rtol=1e-13, maxiter=200)
    return state(jn)[0]


@dataclass
class History:
    """The imposed mechanics, stage by stage (index 0 is the reference scan)."""

    kind: list = field(default_factory=list)
    q: list = field(default_factory=list)
    outside: list = field(default_factory=list)        # Δε outside the band, 3×3
    outside_plastic: list = field(default_factory=list)
    beta_out: list = field(default_factory=list)
    mu_out: list = field(default_factory=list)
    band: list = field(default_factory=list)           # BandState or None
    axial_strain: list = field(default_factory=list)   # Σ of the increments' axial strain
    height: list = field(default_factory=list)         # current specimen height, m


def build_history(stages: list[StagePlan] | None = None) -> History:
    """Integrate the plan: stress, strain increments and the band per stage."""
    stages = plan() if stages is None else stages
    _, bulk = elastic_moduli(SHEAR_MODULUS, POISSON)
    h = History()
    h.kind.append("reference")
    h.q.append(0.0)
    for lst in (h.outside, h.outside_plastic):
        lst.append(np.zeros((3, 3)))
    h.beta_out.append(None)
    h.mu_out.append(None)
    h.band.append(None)
    h.axial_strain.append(0.0)
    h.height.append(HEIGHT)
    for st in stages:
        if st.kind in ("homogeneous", "band+outside"):
            mu = MU_CV + st.beta_out
            q = q_homogeneous(mu, CONFINING)
            plastic = st.dlam_out * triaxial_flow(st.beta_out)
        else:
            q = st.q
            plastic = np.zeros((3, 3))
            mu = None
        d_out = elastic_strain(q - h.q[-1], SHEAR_MODULUS, bulk) + plastic
        band = None
        if st.kind.startswith("band"):
            band = solve_band(q, st.band_shear, plastic, BAND_DIP, BAND_AZIMUTH, CONFINING, MU_CV)
        dh = d_out[2, 2] * h.height[-1] + (band.jump[2] * BAND_THICKNESS if band else 0.0)
        h.kind.append(st.kind)
        h.q.append(q)
        h.outside.append(d_out)
        h.outside_plastic.append(plastic)
        h.beta_out.append(st.beta_out)
        h.mu_out.append(mu)
        h.band.append(band)
        h.axial_strain.append(h.axial_strain[-1] + dh / h.height[-1])
        h.height.append(h.height[-1] + dh)
    return h


# --- the DIC grid and the displacement fields -----------------------------------------------
@dataclass(frozen=True)
class Geometry:
    """Node axes and the specimen in the image frame of the reference scan, m (x y z)."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    centre: np.ndarray      # (x, y) of the axis
    z_bottom: float
    voxel_size: float
    spacing: int

    def nodes(self) -> np.ndarray:
        """Node coordinates ``(n, 3)`` m, x y z, in spam order (Z slowest, X fastest)."""
        zz, yy, xx = np.meshgrid(self.z, self.y, self.x, indexing="ij")
        return np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])


def geometry(spacing: int = SPACING, voxel_size: float = VOXEL_SIZE) -> Geometry:
    """A box of nodes one spacing beyond the specimen; the axis off the nodes by a fraction."""
    h = spacing * voxel_size
    nxy = int(math.ceil((DIAMETER + 2.0 * h) / h)) + 1
    nz = int(math.ceil((HEIGHT + 1.2 * h) / h)) + 1
    first = spacing // 2                                   # spam puts the first node half a window in
    axis_xy = first + np.arange(nxy) * spacing
    axis_z = first + np.arange(nz) * spacing
    cx = (axis_xy[0] + 0.5 * (nxy - 1) * spacing + 0.27 * spacing) * voxel_size
    cy = (axis_xy[0] + 0.5 * (nxy - 1) * spacing - 0.19 * spacing) * voxel_size
    return Geometry(axis_xy * voxel_size, axis_xy * voxel_size, axis_z * voxel_size,
                    np.array([cx, cy]), float((axis_z[0] + 0.6 * spacing) * voxel_size),
                    voxel_size, spacing)


def ramp(xi: np.ndarray) -> np.ndarray:
    """0 below the band, 1 above, linear across it (xi = signed distance / thickness)."""
    return np.clip(xi + 0.5, 0.0, 1.0)


@dataclass
class Kinematics:
    """Where the band and the specimen are in the image of each scan (index k: scan k)."""

    band_point: list            # a point of the band's mid-plane, m
    top: list                   # z of the top platen, m
    radius: list                # m
    offset: list                # lateral shift (x, y) of the block above the band, m


def displacement(points: np.ndarray, d_out: np.ndarray, band: BandState | None, origin: np.ndarray,
                 band_point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Increment u (m) at ``points`` and its gradient ∂u_i/∂x_j, ``(n, 3)``, ``(n, 3, 3)``.

    u = Δε_out (x − x_b) + t j ramp((n·(x − c))/t): continuous, the bottom platen fixed.
    """
    rel = points - origin
    u = rel @ d_out.T
    grad = np.broadcast_to(d_out, (points.shape[0], 3, 3)).copy()
    if band is not None:
        n, _, _ = band_frame(BAND_DIP, BAND_AZIMUTH)
        xi = ((points - band_point) @ n) / BAND_THICKNESS
        u += BAND_THICKNESS * ramp(xi)[:, None] * band.jump[None, :]
        inside = np.abs(xi) < 0.5
        grad[inside] += np.outer(band.jump, n)
    return u, grad


def track(history: History, geo: Geometry) -> Kinematics:
    """Follow the band's mid-plane point, the top platen, the radius and the upper block."""
    origin = np.array([geo.centre[0], geo.centre[1], geo.z_bottom])
    kin = Kinematics([origin + np.array([0.0, 0.0, 0.5 * HEIGHT])], [geo.z_bottom + HEIGHT],
                     [0.5 * DIAMETER], [np.zeros(2)])
    for k in range(1, len(history.q)):
        band, d_out = history.band[k], history.outside[k]
        c = kin.band_point[-1]
        u_c, _ = displacement(c[None, :], d_out, band, origin, c)
        kin.band_point.append(c + u_c[0])
        top = np.array([[geo.centre[0], geo.centre[1], kin.top[-1]]])
        kin.top.append(kin.top[-1] + displacement(top, d_out, band, origin, c)[0][0, 2])
        kin.radius.append(kin.radius[-1] * (1.0 + d_out[0, 0]))
        kin.offset.append(kin.offset[-1] + (BAND_THICKNESS * band.jump[:2] if band else 0.0))
    return kin


# --- spam-ldic output -----------------------------------------------------------------------
#: spam 0.9.1 spam-ldic columns: node, position, the 12 Φ entries row by row (Z, Y, X rows,
#: each F·· then the translation), then the correlation diagnostics.
LDIC_COLUMNS = ("NodeNumber", "Zpos", "Ypos", "Xpos",
                "Fzz", "Fzy", "Fzx", "Zdisp", "Fyz", "Fyy", "Fyx", "Ydisp",
                "Fxz", "Fxy", "Fxx", "Xdisp", "error", "iterations", "returnStatus", "deltaPhiNorm")

SAND, MEMBRANE, FLUID, MASKED = 0, 1, 2, 3
#: Sand nodes failing in each scan, by spam returnStatus: iteration limit, no initial guess
#: (chained on a pixel search that gave NaN), diverged.
FAILURES = {1.0: 3, -7.0: 2, -1.0: 1}


def classify(nodes: np.ndarray, geo: Geometry, kin: Kinematics, k: int) -> np.ndarray:
    """Region of each node's correlation window in the image of scan k (SAND ... MASKED)."""
    hw = 0.5 * geo.spacing * geo.voxel_size
    n, _, _ = band_frame(BAND_DIP, BAND_AZIMUTH)
    above = ramp(((nodes - kin.band_point[k]) @ n) / BAND_THICKNESS)
    axis = geo.centre[None, :] + above[:, None] * kin.offset[k][None, :]
    r = np.hypot(*(nodes[:, :2] - axis).T)
    in_height = (nodes[:, 2] > geo.z_bottom) & (nodes[:, 2] < kin.top[k])
    region = np.full(nodes.shape[0], MASKED)
    region[in_height & (r < kin.radius[k] + 3.0 * hw)] = FLUID
    region[in_height & (r < kin.radius[k] + hw)] = MEMBRANE
    region[in_height & (r < kin.radius[k] - hw)] = SAND
    return region


def stage_table(nodes: np.ndarray, u: np.ndarray, grad: np.ndarray, region: np.ndarray,
                poor: np.ndarray, geo: Geometry, rng: np.random.Generator) -> np.ndarray:
    """The rows of one spam-ldic file (voxels, Z Y X), and the status rules of spam."""
    vs = geo.voxel_size
    m = nodes.shape[0]
    status = np.full(m, 2.0)
    disp = u / vs + rng.normal(0.0, NOISE, size=(m, 3))
    phi = np.eye(3)[None] + grad + rng.normal(0.0, 5e-4, size=(m, 3, 3))
    error = rng.uniform(20.0, 180.0, m)
    iterations = rng.integers(3, 16, m).astype(float)
    dphi = rng.uniform(1e-5, 9e-4, m)

    roll = rng.random(m)
    spurious = (region == MEMBRANE) & (roll < 0.55) | (region == FLUID) & (roll < 0.12)
    disp[spurious] = rng.uniform(-6.0, 6.0, size=(int(spurious.sum()), 3))
    error[spurious] = rng.uniform(400.0, 4000.0, int(spurious.sum()))
    iterations[spurious] = rng.integers(8, 45, int(spurious.sum()))
    stuck = (region == MEMBRANE) & (roll >= 0.55) & (roll < 0.8)
    status[stuck] = 1.0
    iterations[stuck] = 50.0
    dphi[stuck] = rng.uniform(2e-3, 5e-2, int(stuck.sum()))
    disp[stuck] = rng.uniform(-3.0, 3.0, size=(int(stuck.sum()), 3))
    skipped = (region == MASKED) | (region == FLUID) & (roll >= 0.12) | (region == MEMBRANE) & (roll >= 0.8)
    status[skipped] = -5.0

    sand = region == SAND
    status[sand & poor] = -5.0
    # a few transient failures per scan, drawn among the well-textured sand nodes
    pick = rng.choice(np.flatnonzero(sand & ~poor), size=sum(FAILURES.values()), replace=False)
    limit, no_guess, diverged = np.split(pick, np.cumsum([FAILURES[1.0], FAILURES[-7.0]]))
    status[limit] = 1.0
    iterations[limit] = 50.0
    dphi[limit] = rng.uniform(2e-3, 2e-2, limit.size)
    disp[limit] += rng.normal(0.0, 0.3, size=(limit.size, 3))
    status[no_guess] = -7.0
    status[diverged] = -1.0
    iterations[diverged] = rng.integers(5, 50, diverged.size)
    dphi[diverged] = rng.uniform(0.5, 5.0, diverged.size)
    disp[diverged] += rng.normal(0.0, 2.0, size=(diverged.size, 3))

    missing = (status == -5.0) | (status == -7.0)
    disp[missing] = np.nan
    phi[missing] = np.nan
    error[missing] = np.inf
    dphi[missing] = np.inf
    iterations[missing] = 0.0

    zyx = nodes[:, ::-1] / vs
    f = phi[:, ::-1, ::-1]                     # Φ in Z Y X order
    d = disp[:, ::-1]
    table = np.empty((m, len(LDIC_COLUMNS)))
    table[:, 0] = np.arange(m)
    table[:, 1:4] = zyx
    for row in range(3):
        table[:, 4 + 4 * row:7 + 4 * row] = f[:, row, :]
        table[:, 7 + 4 * row] = d[:, row]
    table[:, 16] = error
    table[:, 17] = iterations
    table[:, 18] = status
    table[:, 19] = dphi
    return table


def write_tsv(path: Path, table: np.ndarray) -> None:
    """spam's layout: a header without '#', tab-separated, every value with 7 decimals."""
    np.savetxt(path, table, fmt="%.7f", delimiter="\t", header="\t".join(LDIC_COLUMNS),
               comments="")


# --- the data set ---------------------------------------------------------------------------
def _num(x) -> float | None:
    return None if x is None else float(x)


def _matrix(a: np.ndarray) -> list:
    return [[float(v) for v in row] for row in np.asarray(a)]


def truth_of(history: History, geo: Geometry, kin: Kinematics, good: list[int]) -> dict:
    """The answers, JSON-ready (SI units, tension positive)."""
    young, bulk = elastic_moduli(SHEAR_MODULUS, POISSON)
    n, s, t = band_frame(BAND_DIP, BAND_AZIMUTH)
    kinds = history.kind
    band_stages = [k for k, kind in enumerate(kinds) if kind.startswith("band")]
    elastic = [k for k, kind in enumerate(kinds) if kind == "elastic"]
    q = history.q
    p = [-CONFINING - v / 3.0 for v in q]
    peak = int(np.argmax(q))
    stages = []
    for k in range(len(q)):
        b = history.band[k]
        ev, es = invariants(history.outside[k])
        pv, ps = invariants(history.outside_plastic[k])
        stages.append({
            "stage": k, "kind": kinds[k], "q": float(q[k]), "p": float(p[k]),
            "stress_ratio": float(-q[k] / p[k]), "axial_strain": float(history.axial_strain[k]),
            "outside_strain_increment": _matrix(history.outside[k]),
            "outside_plastic_strain_increment": _matrix(history.outside_plastic[k]),
            "outside_eps_v": ev, "outside_eps_s": es,
            "outside_plastic_eps_v": pv, "outside_plastic_eps_s": ps,
            "homogeneous_beta": _num(history.beta_out[k]),
            "outside_mu": _num(history.mu_out[k]),
            "band_beta": None if b is None else float(b.beta),
            "band_mu": None if b is None else float(b.mu),
            "band_plastic_eps_s": None if b is None else float(b.dlam),
            "band_plastic_strain_increment": None if b is None else _matrix(b.plastic),
            "band_jump_per_thickness": None if b is None else [float(v) for v in b.jump],
            "band_q": None if b is None else float(b.q),
            "band_point": [float(v) for v in kin.band_point[k - 1]] if b is not None else None,
            "good_nodes": None if k == 0 else int(good[k - 1]),
        })
    return {
        "units": "SI (m, Pa); tension positive; z axial; beta > 0 dilative",
        "confining": CONFINING, "young_modulus": young, "poisson": POISSON,
        "shear_modulus": SHEAR_MODULUS, "bulk_modulus": bulk, "mu_cv": MU_CV,
        "elastic_stages": elastic, "last_elastic_stage": max(elastic),
        "first_plastic_stage": max(elastic) + 1,
        "stress_ratio_end_of_elastic": float(-q[max(elastic)] / p[max(elastic)]),
        "stress_ratio_first_yield": float(-q[max(elastic) + 1] / p[max(elastic) + 1]),
        "band_stage": band_stages[0], "peak_stage": peak, "peak_q": float(q[peak]),
        "final_q": float(q[-1]), "last_stage": len(q) - 1,
        "band": {"normal": [float(v) for v in n], "dip_direction": [float(v) for v in s],
                 "strike": [float(v) for v in t], "dip_deg": BAND_DIP, "azimuth_deg": BAND_AZIMUTH,
                 "thickness": BAND_THICKNESS,
                 "point_reference": [float(v) for v in kin.band_point[0]],
                 "point_at_onset": [float(v) for v in kin.band_point[band_stages[0] - 1]],
                 "limit_q_closed_form": {str(k): band_limit_q(history.band[k].mu, history.band[k].beta,
                                                               BAND_DIP, CONFINING)
                                         for k in band_stages if not history.outside_plastic[k].any()},
                 "homogeneous_q_outside": {str(k): q_homogeneous(
                     max(m for m in history.mu_out[:k + 1] if m is not None), CONFINING)
                     for k in band_stages}},
        "specimen": {"centre_x": float(geo.centre[0]), "centre_y": float(geo.centre[1]),
                     "radius": 0.5 * DIAMETER, "z_bottom": geo.z_bottom,
                     "z_top": geo.z_bottom + HEIGHT},
        "grid": {"spacing_voxels": geo.spacing, "voxel_size": geo.voxel_size,
                 "nodes": [len(geo.x), len(geo.y), len(geo.z)]},
        "noise_voxels": NOISE,
        "stages": stages,
    }


def write_dataset(directory, seed: int = 0, spacing: int = SPACING) -> dict:
    """Write the data set into ``directory`` (created) and return the truth (also truth.json)."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    history = build_history()
    geo = geometry(spacing)
    kin = track(history, geo)
    nodes = geo.nodes()
    origin = np.array([geo.centre[0], geo.centre[1], geo.z_bottom])
    poor = rng.random(nodes.shape[0]) < 0.004             # poorly textured spots, every scan
    good = []
    for k in range(1, len(history.q)):
        u, grad = displacement(nodes, history.outside[k], history.band[k], origin,
                               kin.band_point[k - 1])
        region = classify(nodes, geo, kin, k - 1)
        table = stage_table(nodes, u, grad, region, poor, geo, rng)
        good.append(int((table[:, 18] >= 2.0).sum()))
        write_tsv(out / f"stage_{k}.tsv", table)
    lines = ["stage,axial_strain,deviator_stress_kPa"]
    lines += [f"{k},{history.axial_strain[k]:.8f},{history.q[k] / 1e3:.4f}" for k in range(len(history.q))]
    (out / "load_curve.csv").write_text("\n".join(lines) + "\n")
    truth = truth_of(history, geo, kin, good)
    description = {
        "displacements": "incremental", "voxel_size": geo.voxel_size, "confining": CONFINING,
        "format": "spam", "specimen": truth["specimen"],
        "description": ("family B: sand cylinder 30 mm x 75 mm at 200 kPa, 8 stages, band "
                        "dipping 62 deg (azimuth 30 deg) forming one stage before the peak"),
    }
    (out / "dic.json").write_text(json.dumps(description, indent=2) + "\n")
    (out / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    return truth


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Write a family-B manufactured DIC data set.")
    parser.add_argument("out", help="output directory")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--spacing", type=int, default=SPACING, help="node spacing, voxels")
    args = parser.parse_args(argv)
    truth = write_dataset(args.out, seed=args.seed, spacing=args.spacing)
    print(f"{args.out}: {truth['last_stage']} stages, band at stage {truth['band_stage']}, "
          f"peak at stage {truth['peak_stage']} (q = {truth['peak_q'] / 1e3:.1f} kPa)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
