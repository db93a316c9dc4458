"""Where the platen travel of the experiment multiscale model goes after the band forms.

    mpirun -n 2 python benchmarks/band_kinematics.py --out results/band_kinematics
    mpirun -n 2 python benchmarks/band_kinematics.py --data DIR --out OUT      # e.g. tests/dic_family_b.py
    mpirun -n 2 python benchmarks/band_kinematics.py --outside-mu 2.6 --out OUT

The manufactured data sets shear their band as a slab between blocks that only take the
elastic strain of the load's increment: the band's plastic strain is a jump strain
sym(j ⊗ n), with no part in the band's plane. This script runs the model of
``granular-ms demo experiment-multiscale`` (defaults of
:class:`~granular_ms.workflows.experiment_multiscale.ExperimentConfig`, the PIVs looked up by the
model's own γ, ``--drive sample``) and reports, from the
stage before the localisation stage (or ``--from-stage``) to ``--stage`` (default the
demo's map stage):

- the platen travel from the volume integral of Δε_zz, split into its elastic and plastic
  parts and, for the plastic part, into the band (within the half-thickness of the plane
  fitted on the DIC band elements, :func:`granular_ms.dic.band.fit_plane`), its flanks (up to
  twice that) and the rest;
- the mean plastic strain increment of the band within the measured region in the band's
  frame (n the normal, m down the dip, y along the strike), the share of its in-plane part
  (mm, yy, my) in its deviator (0 for a slab) and its −Δε_zz^p/Δε_s^p, against the slab's
  √3 |m_z n_z| (0.66 at a dip of 65°, 1 for triaxial compression);
- the model's mean accumulated ε_s over the measured band elements at ``--stage``, sampled at
  the nearest quadrature point (the demo's) and as the volume average over each DIC element.

``--band-law`` gives the band's points the demo's band law once the band forms.
``--outside-mu MU`` gives the outside μ = MU (β = MU − μ_cv) from the localisation stage's end
on (linear over that stage), so that it does not yield. Writes ``band_kinematics.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
from pathlib import Path

import numpy as np


def _tensor(mandel: np.ndarray) -> np.ndarray:
    """``(n, 6)`` Mandel (xx, yy, zz, √2 yz, √2 xz, √2 xy) → ``(n, 3, 3)``."""
    t = np.zeros((len(mandel), 3, 3))
    for i in range(3):
        t[:, i, i] = mandel[:, i]
    for row, (i, j) in zip((3, 4, 5), ((1, 2), (0, 2), (0, 1))):
        t[:, i, j] = t[:, j, i] = mandel[:, row] / np.sqrt(2.0)
    return t


def _eps_s(t: np.ndarray) -> np.ndarray:
    dev = t - np.trace(t, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) / 3.0
    return np.sqrt(2.0 / 3.0 * np.sum(dev * dev, axis=(-2, -1)))


def main(argv=None) -> dict | None:
    from mpi4py import MPI

    from granular_ms.dic.band import fit_plane
    from granular_ms.providers.dic import DicField
    from granular_ms.workflows import experiment_multiscale as em
    from granular_ms.workflows.parallel import on_root

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", help="DIC data set (default: the manufactured one, into OUT/data)")
    parser.add_argument("--out", default="results/band_kinematics")
    parser.add_argument("--stage", type=int, default=em.ExperimentConfig.map_stage)
    parser.add_argument("--from-stage", type=int, help="start (default: the stage before localisation)")
    parser.add_argument("--outside-mu", type=float, help="outside mu after the localisation stage")
    parser.add_argument("--band-law", choices=em.BAND_LAWS, default=em.ExperimentConfig.band_law,
                        help="the band points' law once the band forms (the demo's --band-law)")
    args = parser.parse_args(argv)
    comm = MPI.COMM_WORLD
    out = Path(args.out)
    # the field below looks its curves up at the predicted end of each step: the model's γ
    cfg = em.ExperimentConfig(data=args.data, band_law=args.band_law, drive="sample")
    data = Path(args.data) if args.data else out / "data"
    if args.data is None:
        on_root(comm, lambda: out.mkdir(parents=True, exist_ok=True) or em.ensure_data(data, em.hostun_spec()),
                "the manufactured data set")
    a = on_root(comm, lambda: em.analyse(data, cfg), "the DIC analysis")
    field = DicField.from_analysis(a, predict=True, extend="slab" if args.band_law in em.SLIP_LAWS else "plane")
    split, spp = int(a.split_stage), int(cfg.steps_per_stage)
    stage = min(int(args.stage), a.num_stages)
    if args.outside_mu is not None:
        b = np.array(field.beta_outside, float)
        b[split:] = args.outside_mu - field.mu_cv
        field = dataclasses.replace(field, beta_outside=b)
    start = split - 1 if args.from_stage is None else int(args.from_stage)
    if not 0 <= start < stage:
        parser.error(f"--from-stage must lie in 0..{stage - 1}")
    keep = {start, stage}
    centres = a.specimen.to_local(a.centres)

    class Keeper(em.StageRecorder):
        """The demo's recorder, keeping the model's strains at the two stages."""

        def write(self, solver, step):
            super().write(solver, step)
            if step % spp == 0 and step // spp in keep:
                plastic = solver.state.get("plastic_strain")
                self.states[step // spp] = {
                    "points": solver.points.points.copy(), "volumes": solver.points.volumes.copy(),
                    "gamma": solver.gamma.copy(), "eps": solver.eps.copy(),
                    "plastic": np.zeros_like(solver.eps) if plastic is None else plastic.copy()}

    rec = Keeper(stage * spp, centres, a.grid.spacing)
    rec.states = {}
    records, _, _ = em.solve_model(a, cfg, comm, None, field=field, recorder=rec)
    gathered = comm.gather(rec.states, root=0)
    if comm.rank != 0:
        return None
    s0, s1 = ({key: np.concatenate([g[k][key] for g in gathered]) for key in gathered[0][k]}
              for k in (start, stage))
    point, normal, half = fit_plane(centres, a.in_band, float(np.min(a.grid.spacing)))
    if normal[2] < 0:
        normal = -normal
    m = np.array([0.0, 0.0, -1.0]) - normal * (-normal[2])
    m /= np.linalg.norm(m)
    frame = np.array([normal, m, np.cross(normal, m)])
    xi = (s1["points"] - point) @ normal
    w = s1["volumes"]
    area = float(w.sum()) / float(a.specimen.height)  # the mesh's, faceted
    d_eps, d_pl = _tensor(s1["eps"] - s0["eps"]), _tensor(s1["plastic"] - s0["plastic"])
    travel = {"total": float(w @ d_eps[:, 2, 2] / area), "plastic": float(w @ d_pl[:, 2, 2] / area)}
    travel["elastic"] = travel["total"] - travel["plastic"]
    zones = {"band": np.abs(xi) <= half, "flanks": (np.abs(xi) > half) & (np.abs(xi) <= 2 * half),
             "rest": np.abs(xi) > 2 * half}
    plastic_travel = {k: float(w[z] @ d_pl[z, 2, 2] / area) for k, z in zones.items()}
    reach = 0.5 * float(np.linalg.norm(a.grid.spacing))
    from scipy.spatial import cKDTree

    near, _ = cKDTree(centres).query(s1["points"])
    core = zones["band"] & (near <= reach)
    mean = np.einsum("n,nij->ij", w[core], d_pl[core]) / w[core].sum()
    local = frame @ mean @ frame.T
    dev = local - np.trace(local) * np.eye(3) / 3.0
    in_plane = float(np.sqrt(dev[1, 1] ** 2 + dev[2, 2] ** 2 + 2 * dev[1, 2] ** 2) / np.sqrt(np.sum(dev ** 2)))
    es = float(_eps_s(mean))
    # the measured band at the stage: nearest quadrature point and DIC-element volume average
    band = em.band_agreement(a, s1["points"], s1["gamma"], stage, cfg.threshold)
    measured = band["measured_gamma"] > cfg.threshold
    dist, idx = cKDTree(centres / a.grid.spacing).query(s1["points"] / a.grid.spacing, p=np.inf)
    inside = dist <= 0.5
    sums = np.bincount(idx[inside], weights=(w * s1["gamma"])[inside], minlength=len(centres))
    vols = np.bincount(idx[inside], weights=w[inside], minlength=len(centres))
    element_mean = np.where(vols > 0, sums / np.where(vols > 0, vols, 1.0), np.nan)
    # the experiment: the load curve's travel, its elastic part (q from the load curve, E from
    # the calibration) and the rest, which the manufactured data sets put in the band's jump
    ea = em.stage_axial_strains(a)
    q_exp = em.experiment_curves(a)["q"]
    c = a.calibration
    young = 9.0 * c.bulk_modulus * c.shear_modulus / (3.0 * c.bulk_modulus + c.shear_modulus)
    height = float(a.specimen.height)
    exp_travel = {"total": -float(ea[stage] - ea[start]) * height,
                  "elastic": -float(q_exp[stage] - q_exp[start]) / young * height}
    exp_travel["plastic"] = exp_travel["total"] - exp_travel["elastic"]
    result = {
        "data": str(data), "stages": [start, stage], "outside_mu": args.outside_mu,
        "experiment_platen_travel_m": exp_travel,
        "q_stages": [float(records[k * spp].q) for k in (start, stage)],
        "platen_travel_m": travel, "plastic_travel_m": plastic_travel,
        "band_plastic_increment_nmy": local.tolist(), "band_plastic_eps_s": es,
        "band_in_plane_share": in_plane, "band_axial_per_shear": float(-mean[2, 2] / es),
        "slab_axial_per_shear": float(np.sqrt(3.0) * abs(m[2] * normal[2])),
        "mean_eps_s_measured": band["mean_eps_s_measured"],
        "mean_eps_s_model_nearest": band["mean_eps_s_model"],
        "mean_eps_s_model_element_average": float(np.nanmean(element_mean[measured])),
    }
    mm = 1e3
    print(f"experiment, stages {start} -> {stage}: platen travel {exp_travel['total'] * mm:+.3f} mm = "
          f"elastic {exp_travel['elastic'] * mm:+.3f} + plastic {exp_travel['plastic'] * mm:+.3f}; q "
          f"{q_exp[start] / 1e3:.1f} -> {q_exp[stage] / 1e3:.1f} kPa")
    print(f"model, stages {start} -> {stage}: platen travel {travel['total'] * mm:+.3f} mm = elastic "
          f"{travel['elastic'] * mm:+.3f} + plastic {travel['plastic'] * mm:+.3f} (band "
          f"{plastic_travel['band'] * mm:+.3f}, flanks {plastic_travel['flanks'] * mm:+.3f}, rest "
          f"{plastic_travel['rest'] * mm:+.3f}); q {result['q_stages'][0] / 1e3:.1f} -> "
          f"{result['q_stages'][1] / 1e3:.1f} kPa")
    print(f"band plastic increment (n, m, y) [[{local[0, 0]:.4f} {local[0, 1]:.4f} {local[0, 2]:.4f}] "
          f"[{local[1, 1]:.4f} {local[1, 2]:.4f}] [{local[2, 2]:.4f}]]: eps_s {es:.4f}, in-plane share "
          f"{in_plane:.2f} (slab 0), -d eps_zz / d eps_s {result['band_axial_per_shear']:.2f} (slab "
          f"{result['slab_axial_per_shear']:.2f}, triaxial 1)")
    print(f"mean eps_s over the measured band at stage {stage}: measured {result['mean_eps_s_measured']:.4f}, "
          f"model {result['mean_eps_s_model_nearest']:.4f} (nearest point), "
          f"{result['mean_eps_s_model_element_average']:.4f} (element average)")
    out.mkdir(parents=True, exist_ok=True)
    (out / "band_kinematics.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING)
    main()
