"""Build the mesh of a run configuration's ``[mesh]`` table and write it to XDMF (for ParaView).

    mpirun -n 2 .venv/bin/python meshes/write_mesh.py meshes/specimen-hex.toml results/meshes/specimen-hex.xdmf

The table is read from ``[mesh]`` (or from the top level of a file without one) and built by
:func:`granular_ms.continuum.meshes.from_config`, exactly as a run does; the file holds the mesh
and its facet tags ``facet_tags`` (1 bottom, 2 top, 3 lateral). Prints the cell count, the volume
and the area of each tag.
"""

import argparse
import tomllib
from pathlib import Path

import dolfinx
import ufl
from mpi4py import MPI

from granular_ms.continuum import compat, meshes


def integral(tagged, measure):
    one = dolfinx.fem.Constant(tagged.mesh, 1.0)
    return tagged.mesh.comm.allreduce(float(dolfinx.fem.assemble_scalar(compat.form(one * measure))), op=MPI.SUM)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", type=Path, help="TOML file with a [mesh] table")
    parser.add_argument("output", type=Path, help="XDMF file to write")
    args = parser.parse_args(argv)
    comm = MPI.COMM_WORLD
    data = tomllib.loads(args.config.read_text())
    tagged = meshes.from_config(comm, data.get("mesh", data))
    if comm.rank == 0:
        args.output.parent.mkdir(parents=True, exist_ok=True)
    comm.Barrier()
    meshes.write_xdmf(tagged, args.output)
    volume = integral(tagged, ufl.dx(domain=tagged.mesh))
    areas = {name: integral(tagged, tagged.ds(tag)) for tag, name in meshes.BOUNDARY_NAMES.items()}
    if comm.rank == 0:
        print(f"{args.output}: {tagged.kind}, {tagged.num_cells_global} {tagged.cell} cells on {comm.size} rank(s)")
        print(f"  volume {volume:.6e} m^3; " + ", ".join(f"{k} {v:.6e} m^2" for k, v in areas.items()))


if __name__ == "__main__":
    main()
