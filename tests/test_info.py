"""``granular-ms info``: the facts it reports, as a table and as JSON."""

import json
import subprocess
import sys

from granular_ms.commands import info


def test_mpi_library_drops_nul_and_keeps_first_line():
    raw = "Open MPI v5.0.7, package: Debian OpenMPI, ident: 5.0.7, repo rev: v5.0.7, Feb 14, 2025\0"
    assert info.mpi_library(raw) == raw[:-1]
    assert info.mpi_library("MPICH Version: 4.2.0\nMPICH Release date: unreleased\n") == "MPICH Version: 4.2.0"
    assert info.mpi_library("\0") == ""


def test_collect_has_no_control_characters():
    facts = info.collect()
    for key, value in facts.items():
        if isinstance(value, str):
            assert value.isprintable(), (key, value)


def test_info_json_is_printable_and_parses():
    out = subprocess.run(
        [sys.executable, "-m", "granular_ms.cli", "info", "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    assert "\0" not in out and "\\u0000" not in out
    facts = json.loads(out)
    assert facts["mpi_size"] >= 1
    assert "dolfinx" in facts
