"""The demo scripts of ``demos/`` as the tests load and run them."""

import importlib.util
from pathlib import Path

from mpi4py import MPI

DEMOS = Path(__file__).parents[1] / "demos"


def load_demo(script: str):
    """The module of ``demos/<script>`` (e.g. ``"semiconcurrent.py"``), loaded from its file."""
    path = DEMOS / script
    spec = importlib.util.spec_from_file_location(f"{path.stem}_demo", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def reduced_run(tmp_path_factory, script: str, tag: str, comm=MPI.COMM_WORLD):
    """``demos/<script> --reduced`` into a directory every rank sees: (module, out, summary)."""
    out = Path(comm.bcast(str(tmp_path_factory.mktemp(tag)) if comm.rank == 0 else None))
    demo = load_demo(script)
    summary = demo.main(["--reduced", "--out", str(out)])
    return demo, out, summary
