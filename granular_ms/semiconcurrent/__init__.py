"""Semi-concurrent coupling: live grain cells in the continuum's hot elements.

Each load step, a hot element's cell is driven by the element's deviatoric strain increment of
the last accepted step, with its mean stress servo-held at the element's; it answers μ = −q/p
and β = Δε_v/Δε_s of that increment, which the element uses, frozen, in the next step (explicit
in the PIVs, as in the hierarchical scheme). The pieces, one job each:

- :mod:`.elements` — quadrature points grouped into elements with ids that do not depend on
  the mesh partition;
- :mod:`.hot` — which elements are hot (all, a region, or γ above a threshold, latched);
- :mod:`.cell` — what a grain cell provides (:class:`~.cell.GrainCell`) and answers;
- :mod:`.farm` — the cells spread over the ranks by cost, independently of the partition,
  driven and retried at smaller increments when they do not reach equilibrium;
- :mod:`.servo` — a proportional–integral law (pure Python) for holding a cell's mean stress;
- :mod:`.lammps_cell` — a periodic grain cell run by LAMMPS in-process
  (:class:`~.lammps_cell.LammpsCell`).

The provider that ties them to the continuum is :class:`granular_ms.providers.live_cells.LiveCellField`.
"""
