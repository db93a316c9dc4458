"""Bad values through the command line: configuration keys, options, data files and checkpoints.

Every case runs ``granular-ms`` in a subprocess (:mod:`cli_cases`) and checks the exit code, the
one error line naming the file and key or the option, that no traceback is printed, and where a
result exists already, that it is byte-identical afterwards. The ``ranks=2`` cases run under
``mpirun -n 2`` within the timeout of :func:`cli_cases.run_cli`, so a value refused on one rank
only would show as a hang. The cases launch ``mpirun`` themselves: no ``mpi`` marker, they run
in the serial pass.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from cli_cases import (assert_clean_error, assert_no_leftovers, assert_unchanged, copy_tree,
                       run_cli, small_triaxial, tree_digest)

DEM = ["--particles", "120", "--axial-strain", "0.004", "--snapshot-spacing", "0.002",
       "--inertial-number", "5e-3", "--seed", "3", "--block-steps", "500", "--no-progress"]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """The small configuration and one finished DEM run (with its checkpoint), made once."""
    root = tmp_path_factory.mktemp("bad_values")
    small_triaxial(root / "small.toml")
    res = run_cli(["dem", "triaxial", *DEM, "--out", "dem"], cwd=root)
    assert res.code == 0, res.describe()
    assert (root / "dem" / "checkpoint.npz").is_file()
    return root


@pytest.fixture
def work(base, tmp_path):
    copy_tree(base / "dem", tmp_path / "dem")
    shutil.copy(base / "small.toml", tmp_path / "small.toml")
    return tmp_path


def _edit(work: Path, old: str, new: str, name: str = "bad.toml") -> Path:
    text = (work / "small.toml").read_text()
    assert old in text, old
    path = work / name
    path.write_text(text.replace(old, new, 1))
    return path


# ------------------------------------------------------------------------------ configuration
#: (old text of small.toml, new text, needles of the error line)
CONFIG_CASES = {
    "confining zero": ("confining = 100e3", "confining = 0", "[loading] confining = 0: must be > 0 (Pa)"),
    "confining inf": ("confining = 100e3", "confining = inf", "[loading] confining = inf: must be a finite number"),
    "confining 1e300": ("confining = 100e3", "confining = 1e300",
                        "[loading] confining = 1e+300: must be <= 1e+10 (Pa)"),
    "mu at the cone's limit": ("mu = 1.2", "mu = 3.0", "[provider] mu = 3.0: must be < 3", "3 mu sigma_c / (3 - mu)"),
    "mu negative": ("mu = 1.2", "mu = -0.1", "[provider] mu = -0.1: must be >= 0"),
    "xdmf as a string": ('dir = "out"', 'dir = "out"\nxdmf = "no"', '[output] xdmf = "no": must be true or false'),
    "steps as a boolean": ("steps = 3", "steps = true", "[loading] steps = true: must be an integer, not the boolean"),
    "steps as a float": ("steps = 3", "steps = 3.0", "[loading] steps = 3.0: must be an integer, not the float"),
    "no steps": ("steps = 3", "steps = 0", "[loading] steps = 0: must be >= 1"),
    "shear modulus 1e300": ("shear_modulus = 2.6e6", "shear_modulus = 1e300",
                            "[material] shear_modulus = 1e+300: must be <= 1e+12 (Pa)"),
    "poisson 0.5": ("poisson = 0.3", "poisson = 0.5", "[material] poisson = 0.5: must be < 0.5"),
    "poisson nan": ("poisson = 0.3", "poisson = nan", "[material] poisson = nan: must be a finite number"),
    "axial strain negative": ("axial_strain = 0.01", "axial_strain = -0.01",
                              "[loading] axial_strain = -0.01: must be > 0"),
    "ill-posed return map": ("beta = 0.2", "beta = -2.0", "[provider] beta = -2.0", "3G + K mu beta > 0"),
    "mesh size above the specimen": ("size = 0.004", "size = 0.03", "[mesh] size = 0.03: must be < 0.011 (m)"),
    "mesh size negative": ("size = 0.004", "size = -0.001", "[mesh] size = -0.001: must be > 0 (m)"),
    "mesh size beyond the memory": ("size = 0.004", "size = 1e-7", "[mesh] size = 1e-07", "are available",
                                    "--no-size-check"),
    "unknown cell": ('cell = "hexahedron"', 'cell = "prism"', '[mesh] cell = "prism": must be one of'),
    "unknown solver key": ("[provider]", "[solver]\nlinera = \"mumps\"\n[provider]",
                           "[solver] unknown key(s) ['linera']"),
    "unknown linear solver": ("[provider]", "[solver]\nlinear = \"lu\"\n[provider]",
                              '[solver] linear = "lu": must be one of'),
    "negative cuts": ("[provider]", "[solver]\nmax_cuts = -1\n[provider]", "[solver] max_cuts = -1: must be >= 0"),
    "displacement degree 3": ("[provider]", "[solver]\ndisplacement_degree = 3\n[provider]",
                              "[solver] displacement_degree = 3: must be <= 2"),
    "platens as a boolean": ("steps = 3", "steps = 3\nplatens = true", "[loading] platens = true: must be one of"),
    "schedule not ending at the axial strain": ("steps = 3", "steps = 3\nschedule = [0.001, 0.002, 0.003]",
                                                "[loading] schedule"),
    "box with two lengths": ('kind = "cylinder"\ndiameter = 0.011\nheight = 0.022\ncell = "hexahedron"\nsize = 0.004',
                             'kind = "box"\nlengths = [0.01, 0.01]',
                             "[mesh] lengths = [0.01, 0.01]: must hold 3 values"),
    "box with a fractional cell count": ('kind = "cylinder"\ndiameter = 0.011\nheight = 0.022\n'
                                         'cell = "hexahedron"\nsize = 0.004',
                                         'kind = "box"\nlengths = [0.01, 0.01, 0.01]\ncells = [2, 2, 2.5]',
                                         "[mesh] cells = [2, 2, 2.5]: entry 3 (2.5) must be an integer"),
    "grid not increasing": ('kind = "cylinder"\ndiameter = 0.011\nheight = 0.022\ncell = "hexahedron"\nsize = 0.004',
                            'kind = "grid"\nx = [0.0, 0.01]\ny = [0.0, 0.01]\nz = [0.0, 0.01, 0.005]',
                            "[mesh] z = [0.0, 0.01, 0.005]: must increase strictly"),
    "table provider with nan": ('name = "constant"\nmu = 1.2\nbeta = 0.2',
                                'name = "table"\ngamma = [0.0, 0.1]\nmu = [1.2, nan]\nbeta = [0.2, 0.0]',
                                "[provider] mu = [1.2, nan]: entry 2 (nan) must be a finite number"),
    "table provider of unequal lengths": ('name = "constant"\nmu = 1.2\nbeta = 0.2',
                                          'name = "table"\ngamma = [0.0, 0.1]\nmu = [1.2]\nbeta = [0.2, 0.0]',
                                          "[provider]: gamma, mu and beta must have the same length"),
    "dem provider with too few spheres": ('name = "constant"\nmu = 1.2\nbeta = 0.2',
                                          'name = "dem"\nrun = "d"\ntriaxial = {n_particles = 3}',
                                          "[provider.triaxial] n_particles = 3: must be >= 64"),
    "dic provider with an unknown frame": ('name = "constant"\nmu = 1.2\nbeta = 0.2',
                                           'name = "dic"\nanalysis = "a"\nframe = "lab"',
                                           '[provider] frame = "lab": must be one of'),
}


@pytest.mark.parametrize("case", sorted(CONFIG_CASES))
def test_bad_configuration_value(work, case):
    old, new, *needles = CONFIG_CASES[case]
    _edit(work, old, new)
    res = run_cli(["triaxial", "bad.toml", "--out", "out"], cwd=work)
    assert_clean_error(res, 2, "bad.toml", *needles)
    assert not (work / "out").exists()
    assert_no_leftovers(work / "out")


def test_size_refusal_names_the_estimate_and_the_override(work):
    _edit(work, "size = 0.004", "size = 0.0002")
    res = run_cli(["triaxial", "bad.toml", "--out", "out"], cwd=work)
    line = assert_clean_error(res, 2, "bad.toml", "[mesh] size = 0.0002", "--no-size-check")
    assert "425,920 hexahedron cells" in line and "GB" in line
    assert not (work / "out").exists()


def test_no_size_check_runs_a_small_problem(work):
    res = run_cli(["triaxial", "small.toml", "--out", "out", "--no-size-check"], cwd=work)
    assert res.code == 0, res.describe()
    assert (work / "out" / "summary.json").is_file()


@pytest.mark.parametrize("case", ["confining zero", "xdmf as a string", "mu at the cone's limit",
                                  "mesh size beyond the memory"])
def test_bad_configuration_value_on_two_ranks(work, case):
    old, new, *needles = CONFIG_CASES[case]
    _edit(work, old, new)
    res = run_cli(["triaxial", "bad.toml", "--out", "out"], cwd=work, ranks=2)
    assert_clean_error(res, 2, "bad.toml", *needles)
    assert not (work / "out").exists()


# ------------------------------------------------------------------------------ options
#: (command line, needles of argparse's usage error)
OPTION_CASES = {
    "dem: 3 particles": (["dem", "triaxial", "--particles", "3", "--out", "new"], "--particles", "must be >= 64"),
    "dem: particles not an integer": (["dem", "triaxial", "--particles", "1e3", "--out", "new"],
                                      "--particles", "not an integer"),
    "dem: inertial number inf": (["dem", "triaxial", "--inertial-number", "inf", "--out", "new"],
                                 "--inertial-number", "finite"),
    "dem: inertial number 0.5": (["dem", "triaxial", "--inertial-number", "0.5", "--out", "new"],
                                 "--inertial-number", "must be <= 0.01"),
    "dem: zero confining": (["dem", "triaxial", "--confining", "0", "--out", "new"], "--confining", "must be > 0 (Pa)"),
    "dem: negative seed": (["dem", "triaxial", "--seed", "-1", "--out", "new"], "--seed", "must be >= 0"),
    "dem: time step factor 1": (["dem", "triaxial", "--dt-factor", "1", "--out", "new"],
                                "--dt-factor", "must be <= 0.5"),
    "dem: checkpoint interval 0": (["dem", "triaxial", "--checkpoint-every", "0", "--out", "new"],
                                   "--checkpoint-every", "must be > 0"),
    "pivs: even smoothing window": (["pivs", "dem", "--smooth", "2", "--out", "new"], "--smooth", "must be odd"),
    "pivs: mu_cv 3": (["pivs", "dem", "--mu-cv", "3", "--out", "new"], "--mu-cv", "must be < 3"),
    "pivs: reference stage -1": (["pivs", "dem", "--reference", "-1", "--out", "new"], "--reference", "must be >= 0"),
    "dic synthesize: poisson 0.5": (["dic", "synthesize", "new", "--poisson", "0.5"], "--poisson", "must be < 0.5"),
    "dic synthesize: band dip nan": (["dic", "synthesize", "new", "--band-dip", "nan"], "--band-dip", "finite"),
    "dic analyse: plastic fraction 1.5": (["dic", "analyse", "dem", "--out", "new", "--plastic-fraction", "1.5"],
                                          "--plastic-fraction", "must be < 1"),
    "demo dem: inertial number inf": (["demo", "dem-multiscale", "--out", "new", "--inertial-number", "inf"],
                                      "--inertial-number", "finite"),
    "demo experiment: negative mesh size": (["demo", "experiment-multiscale", "--out", "new", "--mesh-size", "-1"],
                                            "--mesh-size", "must be > 0"),
}


@pytest.mark.parametrize("case", sorted(OPTION_CASES))
def test_bad_option_value(work, case):
    argv, *needles = OPTION_CASES[case]
    res = run_cli(argv, cwd=work)
    assert_clean_error(res, 2, "argument", *needles)
    assert not (work / "new").exists()


@pytest.mark.parametrize("case", ["dem: 3 particles", "dem: inertial number inf"])
def test_bad_option_value_on_two_ranks(work, case):
    argv, *needles = OPTION_CASES[case]
    res = run_cli(argv, cwd=work, ranks=2)
    assert_clean_error(res, 2, "argument", *needles)


def test_experiment_demo_beyond_the_machine_is_refused_before_meshing(work):
    # the specimen's size comes from the data set, so the estimate runs after its analysis
    from dic_family_b import write_dataset

    write_dataset(work / "data")
    res = run_cli(["demo", "experiment-multiscale", "--out", "new", "--data", "data",
                   "--mesh-size", "1e-6"], cwd=work)
    assert_clean_error(res, 2, "--mesh-size 1e-06", "--no-size-check")
    assert not (work / "new").exists()


def test_dem_beyond_the_machine_is_refused_before_anything(work):
    res = run_cli(["dem", "triaxial", "--particles", "9000000", "--out", "new", "--no-progress"], cwd=work)
    assert_clean_error(res, 2, "--particles 9000000", "days", "--no-size-check")
    assert not (work / "new").exists()


# ------------------------------------------------------------------------------ data files
def test_pivs_of_a_single_stage_is_refused(work):
    single = work / "single"
    single.mkdir()
    shutil.copy(work / "dem" / "snapshot_0000.npz", single)
    res = run_cli(["pivs", "single", "--out", "p"], cwd=work)
    assert_clean_error(res, 2, "single", "at least 2")
    assert not (work / "p").exists()


def test_pivs_of_a_truncated_snapshot_names_it(work):
    snap = work / "dem" / "snapshot_0001.npz"
    data = snap.read_bytes()
    snap.write_bytes(data[: len(data) // 2])
    res = run_cli(["pivs", "dem", "--out", "p"], cwd=work)
    assert_clean_error(res, 2, str(Path("dem") / "snapshot_0001.npz"), "is not a valid .npz file (truncated?)")
    assert "BadZipFile" not in res.stderr.split("truncated?)")[0]


def test_dem_provider_of_a_single_stage_is_refused_on_two_ranks(work):
    """A DEM run with one recorded stage has no increment: β is undefined. The run is refused on
    every rank, naming the provider, instead of "succeeding" with β = NaN."""
    single = work / "single"
    single.mkdir()
    shutil.copy(work / "dem" / "snapshot_0000.npz", single)
    shutil.copy(work / "dem" / "run.json", single)
    _edit(work, 'name = "constant"\nmu = 1.2\nbeta = 0.2', 'name = "dem"\nrun = "single"')
    res = run_cli(["triaxial", "bad.toml", "--out", "out"], cwd=work, ranks=2)
    assert_clean_error(res, 2, "provider 'dem'", "undefined")
    assert not (work / "out").exists()


def test_dem_provider_with_an_edited_run_json(work):
    (work / "dem" / "run.json").write_text('{"completed": true, "config": ')
    _edit(work, 'name = "constant"\nmu = 1.2\nbeta = 0.2',
          'name = "dem"\nrun = "dem"\ntriaxial = {n_particles = 120}')
    res = run_cli(["triaxial", "bad.toml", "--out", "out"], cwd=work)
    assert_clean_error(res, 2, str(Path("dem") / "run.json"), "not valid JSON")


# ------------------------------------------------------------------------------ checkpoints
def _rewrite_checkpoint(path: Path, **changes) -> None:
    """Rewrite a checkpoint as an editing user would: every member, some changed."""
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    for key, value in changes.items():
        data[key.replace("__", "/")] = value
    with open(path, "wb") as f:
        np.savez(f, **data)


def _info(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as npz:
        return json.loads(str(npz["info"]))


def _edited_info(path: Path, edit) -> np.ndarray:
    payload = _info(path)
    edit(payload)
    return np.array(json.dumps(payload))


def _restart(work: Path):
    before = tree_digest(work / "dem")
    res = run_cli(["dem", "triaxial", "--restart", "--out", "dem", "--no-progress"], cwd=work)
    return res, before


def test_truncated_checkpoint(work):
    ck = work / "dem" / "checkpoint.npz"
    ck.write_bytes(ck.read_bytes()[:1000])
    res, before = _restart(work)
    assert_clean_error(res, 2, f"checkpoint {Path('dem') / 'checkpoint.npz'}", "truncated?")
    assert_unchanged(work / "dem", before)


CHECKPOINT_CASES = {
    "info not JSON": (lambda ck: {"info": np.array("{not json")}, "field 'info' is not valid JSON"),
    "phase missing": (lambda ck: {"info": _edited_info(ck, lambda p: p["info"].pop("phase"))}, "missing key 'phase'"),
    "unknown phase": (lambda ck: {"info": _edited_info(ck, lambda p: p["info"].update(phase="melting"))},
                      "key 'phase' must be one of"),
    "engine scalars missing": (lambda ck: {"info": _edited_info(ck, lambda p: p.pop("engine"))},
                               "missing key 'engine'"),
    "positions of the wrong shape": (lambda ck: {"engine__pos": np.zeros((5, 3))},
                                     "field 'engine/pos' has shape (5, 3)"),
    "pair index out of range": (lambda ck: {"engine__pair_i": np.full(len(np.load(ck)["engine/pair_i"]), 10**6)},
                                "'engine/pair_i' holds particle indices outside"),
    "NaN positions": (lambda ck: {"engine__pos": np.full_like(np.load(ck)["engine/pos"], np.nan)},
                      "field 'engine/pos' holds"),
    "NaN reference positions": (lambda ck: {"extra__pos_ref": np.full_like(np.load(ck)["extra/pos_ref"], np.nan)},
                                "field 'extra/pos_ref' holds"),
    "bad configuration": (lambda ck: {"info": _edited_info(ck, lambda p: p["info"]["config"].update(kappa=-1.0))},
                          "key 'config'", "kappa = -1.0: must be >= 10"),
}


@pytest.mark.parametrize("case", sorted(CHECKPOINT_CASES))
def test_edited_checkpoint_is_named_and_not_restarted(work, case):
    """A finished run restarted from an edited checkpoint is refused (before, a NaN state was
    restarted, exited 0 and was saved again)."""
    ck = work / "dem" / "checkpoint.npz"
    change, *needles = CHECKPOINT_CASES[case]
    _rewrite_checkpoint(ck, **change(ck))
    res, before = _restart(work)
    assert_clean_error(res, 2, f"checkpoint {Path('dem') / 'checkpoint.npz'}", *needles)
    assert_unchanged(work / "dem", before)


def test_nan_checkpoint_on_two_ranks(work):
    ck = work / "dem" / "checkpoint.npz"
    _rewrite_checkpoint(ck, engine__vel=np.full_like(np.load(ck)["engine/vel"], np.inf))
    before = tree_digest(work / "dem")
    res = run_cli(["dem", "triaxial", "--restart", "--out", "dem", "--no-progress"], cwd=work, ranks=2)
    assert_clean_error(res, 2, f"checkpoint {Path('dem') / 'checkpoint.npz'}", "'engine/vel' holds")
    assert_unchanged(work / "dem", before)


# ------------------------------------------------------------------------------ provider answers
@pytest.mark.parametrize("ranks", [1, 2])
@pytest.mark.parametrize("rows, needles", [
    ("0.0,3.5,0.1\n1.0,3.5,0.1\n", ("mu = 3.5", "must lie in [0, 3)")),
    ("0.0,1.2,-2.0\n1.0,1.2,-2.0\n", ("beta = -2", "3G + K mu beta > 0")),
])
def test_a_provider_answer_outside_the_model_stops_the_run(work, ranks, rows, needles):
    """The table of a file is not seen by the configuration check: its answers are checked at
    every load step, on every rank, and the run stops naming the provider and its file."""
    (work / "pivs.csv").write_text("gamma,mu,beta\n" + rows)
    _edit(work, 'name = "constant"\nmu = 1.2\nbeta = 0.2', 'name = "table"\nfile = "pivs.csv"')
    res = run_cli(["triaxial", "bad.toml", "--out", "out"], cwd=work, ranks=ranks)
    assert_clean_error(res, 2, "provider 'table' (pivs.csv)", "load step 1", *needles)
    assert not (work / "out").exists()
    assert_no_leftovers(work / "out")
