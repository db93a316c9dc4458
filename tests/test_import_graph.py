"""The package's import graph, read from the sources (ast): the continuum layer never imports a
provider implementation, and the settings and the configuration never import the FE stack."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "granular_ms"
FE_STACK = {"dolfinx", "ufl", "basix", "ffcx", "petsc4py"}
#: What the continuum may import of the providers: the seam's types only.
PROVIDER_SEAM = "granular_ms.providers.base"


def imports(path: Path) -> set[str]:
    """Every module ``path`` imports, at module level or inside functions (absolute names)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1])
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parent + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)  # a submodule, maybe
    return found


def test_continuum_imports_no_provider_implementation():
    modules = sorted((PACKAGE / "continuum").glob("*.py"))
    assert len(modules) >= 8
    for path in modules:
        for name in imports(path):
            if name == "granular_ms.providers" or name.startswith("granular_ms.providers."):
                assert name == PROVIDER_SEAM or name.startswith(PROVIDER_SEAM + "."), f"{path.name} imports {name}"


def test_settings_and_config_import_no_fe_stack():
    for name in ("settings.py", "config.py", "config_keys.py", "validation.py", "errors.py"):
        roots = {m.split(".")[0] for m in imports(PACKAGE / name)}
        assert not roots & FE_STACK, f"{name} imports {sorted(roots & FE_STACK)}"
        inside = {m for m in imports(PACKAGE / name) if m.startswith("granular_ms.continuum")}
        assert not inside, f"{name} imports {sorted(inside)}"


def test_the_parser_sees_imports_inside_functions():
    probe = PACKAGE / "continuum" / "output.py"  # imports the solver module inside a function
    assert "granular_ms.continuum.triaxial" in imports(probe)
