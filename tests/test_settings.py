"""Reading and validating a run configuration needs no FE stack; the settings live outside it."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FE_STACK = ("dolfinx", "ufl", "basix", "petsc4py", "ffcx")

PROBE = """
import sys
from granular_ms import config
cfg = config.load(sys.argv[1])
assert cfg.loading.steps > 0 and cfg.material.bulk_modulus > 0
loaded = sorted({m.split(".")[0] for m in sys.modules} & set(sys.argv[2:]))
print("FE:" + ",".join(loaded))
"""


def test_reading_a_configuration_imports_no_fe_stack():
    proc = subprocess.run([sys.executable, "-c", PROBE, str(ROOT / "demos" / "triaxial_constant.toml"), *FE_STACK],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "FE:", proc.stdout


def test_the_solver_module_re_exports_the_settings():
    from granular_ms import settings
    from granular_ms.continuum import triaxial

    for name in ("Material", "Loading", "SolverOptions", "PLATENS"):
        assert getattr(triaxial, name) is getattr(settings, name)
