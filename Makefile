# granular-ms: the two commands of the README, and a few helpers.
#   make demo   set up if needed, then run the main job
#   make test   set up if needed, then ruff, then the serial suite, then the MPI tests on 2 ranks

VENV    := .venv
PY      := $(VENV)/bin/python
NP      ?= 2
# Open MPI refuses root without these; --oversubscribe lets 2 ranks run on any core count.
MPIRUN  ?= mpirun --allow-run-as-root --oversubscribe -n $(NP)
PYTEST  ?= $(PY) -m pytest
# Each run keeps its JIT caches inside the tree, so serial and MPI jobs share warm caches
# and nothing depends on the user's home directory.
export XDG_CACHE_HOME ?= $(CURDIR)/.cache
export NUMBA_CACHE_DIR ?= $(CURDIR)/.cache/numba
export MPLBACKEND := Agg
# More ranks than cores for any mpirun the tests start themselves: Open MPI 4 reads the first
# variable, Open MPI 5 (Debian 13) only the second; each ignores the other's.
export OMPI_MCA_rmaps_base_oversubscribe := 1
export PRTE_MCA_rmaps_default_mapping_policy := :oversubscribe

.PHONY: setup demo lint test test-serial test-mpi bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: scripts/setup pyproject.toml
	scripts/setup

# The paper's two multiscale computations on 2 ranks: the DEM triaxial (1800 spheres, cached
# in results/dem_multiscale/dem) against its 8-brick and 1-cell models, then the manufactured
# DIC experiment against its gmsh-cylinder model. Figures and summary.json in results/.
demo: setup
	$(VENV)/bin/granular-ms info
	$(MPIRUN) $(PY) demos/dem_multiscale.py --out results/dem_multiscale
	$(MPIRUN) $(PY) demos/experiment_multiscale.py --out results/experiment_multiscale
	@echo "figures: results/dem_multiscale/fig8_response.png (q, eps_v vs eps_s: DEM vs multiscale),"
	@echo "         results/dem_multiscale/fig7_pivs_cells_8.png, results/experiment_multiscale/fig1[0-3]_*.png;"
	@echo "numbers: results/*/summary.json"

# ruff as configured in pyproject.toml; any finding fails the build before the tests run.
lint: setup
	$(VENV)/bin/ruff check .

test: setup
	$(MAKE) --no-print-directory lint
	$(MAKE) --no-print-directory test-serial
	$(MAKE) --no-print-directory test-mpi

test-serial:
	scripts/run-pytest $(PYTEST) -q

test-mpi:
	scripts/run-pytest $(MPIRUN) $(PY) -m pytest -q -m mpi -p no:cacheprovider

bench: setup
	$(PY) benchmarks/fem_triaxial.py

clean:
	rm -rf $(VENV) .cache .pytest_cache .ruff_cache *.egg-info results
