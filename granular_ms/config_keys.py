"""Every key of a run configuration with its type, unit, range and default.

The tables ``[mesh]`` (one key set per kind), ``[material]``, ``[loading]``, ``[solver]``,
``[output]``, ``[provider]`` (one key set per built-in provider) and ``[provider.triaxial]``
(the built-in DEM's triaxial test) are lists of :class:`~granular_ms.validation.Key`. The
dataclasses that use them (:class:`~granular_ms.settings.Material`, ``Loading``,
``SolverOptions``, :class:`~granular_ms.dem.triaxial.TriaxialConfig`) check their fields with
the same keys, the command lines build their option types from them
(:mod:`granular_ms.commands.types`), and ``docs/configuration.md`` is generated from them
(``python -m granular_ms.config_keys``), so the three cannot drift apart.

Units are SI; stresses are given as positive magnitudes (the code is tension positive).
Upper bounds are physical (no granular material is stiffer than diamond, G ≤ 1e12 Pa) or
numerical (small strain, ε_a ≤ 0.5); they also keep values such as 1e300 from overflowing.
"""

from __future__ import annotations

from granular_ms.validation import (REQUIRED, Choice, Flag, Integer, Key, Real, Reals, Table, Text,
                                    Texts, describe)

#: The friction coefficient of the Drucker–Prager cone: in triaxial compression at confining σ_c
#: the cone yields at q_f = 3μσ_c/(3 − μ), which is finite only for μ < 3.
MU_WHY = "the cone yields in triaxial compression at q_f = 3 mu sigma_c / (3 - mu), never for mu >= 3"
MU = Real(ge=0.0, lt=3.0, why=MU_WHY)
BETA = Real(gt=-3.0, lt=3.0, why="|beta| < 3, as mu")
DRIVES = ("local", "global")

MATERIAL = [
    Key("shear_modulus", Real("Pa", gt=0.0, le=1e12), REQUIRED, "shear modulus G"),
    Key("poisson", Real(gt=-1.0, lt=0.5, why="the bulk modulus K must be positive and finite"), 0.3,
        "Poisson's ratio ν (K = 2G(1 + ν)/(3(1 − 2ν)))"),
]

LOADING = [
    Key("confining", Real("Pa", gt=0.0, le=1e10, why="a cohesionless cone has no strength without confinement"),
        REQUIRED, "confining pressure σ_c, a magnitude"),
    Key("axial_strain", Real(gt=0.0, le=0.5, why="small-strain model"), REQUIRED,
        "final axial strain ε_a, a magnitude (compression)"),
    Key("steps", Integer(ge=1, le=100_000), REQUIRED, "number of load steps"),
    Key("platens", Choice(("frictionless", "rough")), "frictionless", "platen contact"),
    Key("schedule", Reals(Real(gt=0.0, le=0.5), increasing=True), None,
        "axial strain at the end of every step (`steps` values ending at `axial_strain`); default: equal steps",
        optional=True),
]

SOLVER = [
    Key("linear", Choice(("mumps", "gamg", "hypre", "auto")), "mumps",
        "linear solver: MUMPS LU, GMRES + GAMG or hypre, or auto (GAMG above 20 000 dofs)"),
    Key("tangent", Choice(("consistent", "continuum")), "consistent",
        "Newton tangent: consistent, or the paper's continuum tangent (Eq. 2.9)"),
    Key("rtol", Real(gt=0.0, lt=1.0), 1e-9, "Newton tolerance on the residual, relative to the load"),
    Key("max_iterations", Integer(ge=1, le=1000), 25, "Newton iterations per step before a cut"),
    Key("max_cuts", Integer(ge=0, le=30), 6, "halvings of a step that fails"),
    Key("displacement_degree", Integer(ge=1, le=2), None,
        "polynomial degree of the displacement; default 1 on hexahedra, 2 on tetrahedra", optional=True),
]

OUTPUT = [
    Key("dir", Text(what="directory"), "out", "output directory (the command line's --out overrides it)"),
    Key("xdmf", Flag(), True, "write fields.xdmf (u, σ, ε_s, γ, μ, β per step)"),
    Key("checkpoint", Flag(), False,
        "write a checkpoint after every load step (`restart/` in the output directory, removed when the "
        "run ends): an interrupted or failed run is kept next to it (`.NAME.partial`) and "
        "`granular-ms triaxial --restart` continues it"),
]

LENGTH = Real("m", gt=0.0, le=100.0)
COORDINATE = Real("m", ge=-1e3, le=1e3)
CELL = Key("cell", Choice(("hexahedron", "tetrahedron")), "hexahedron", "element type")

MESH_KIND = Key("kind", Choice(("cylinder", "box", "grid")), REQUIRED, "mesh kind")
MESH = {
    "cylinder": [
        MESH_KIND,
        Key("diameter", LENGTH, REQUIRED, "specimen diameter, axis z, centred on x = y = 0"),
        Key("height", LENGTH, REQUIRED, "specimen height, base at z = 0"),
        Key("size", Real("m", gt=0.0), REQUIRED, "characteristic element size, < diameter and < height"),
        CELL,
    ],
    "box": [
        MESH_KIND,
        Key("lengths", Reals(LENGTH, length=3), REQUIRED, "edge lengths along x, y, z"),
        Key("cells", Reals(Integer(ge=1, le=1000), length=3), [2, 2, 2], "bricks along x, y, z"),
        Key("origin", Reals(COORDINATE, length=3), [0.0, 0.0, 0.0], "lowest corner"),
        CELL,
    ],
    "grid": [
        MESH_KIND,
        Key("x", Reals(COORDINATE, min_length=2, increasing=True), REQUIRED, "node x coordinates"),
        Key("y", Reals(COORDINATE, min_length=2, increasing=True), REQUIRED, "node y coordinates"),
        Key("z", Reals(COORDINATE, min_length=2, increasing=True), REQUIRED, "node z coordinates"),
    ],
}

PROVIDER_NAME = Key("name", Text(what="provider name"), REQUIRED,
                    "constant, table, dem, liggghts, dic, live, or a plug-in's entry-point name")
#: Fewest spheres of a live periodic grain cell.
MIN_CELL_PARTICLES = 20
CELLS_SPEC = Key("cells", Text(what="cells specification"), "octants",
                 'unit cells: "octants", "grid:NX,NY,NZ" or "labels:FILE"')
#: The options of the upscaling pipeline (:class:`granular_ms.micro.upscale.UpscaleOptions`):
#: ``granular-ms pivs`` and the ``dem`` and ``liggghts`` providers take the same.
UPSCALE = [
    CELLS_SPEC,
    Key("reference_stage", Integer(ge=0, le=10**9), None, "reference stage (default: the first)", optional=True),
    Key("increments", Choice(("reference", "updated")), "reference", "hull configuration of the strain increments"),
    Key("mu_cv", MU, None, "use μ = β + μ_cv (Eq. 2.16) instead of −q/p", optional=True),
    Key("smooth", Integer(ge=1, le=1001), 1, "β smoothing window, odd number of increments (1: none)"),
    Key("smooth_mu", Flag(), False, "also smooth μ from stress"),
    Key("elastic_range", Choice(("raw", "hold")), "raw",
        "μ over the linear part of the test: as measured (raw), or held at its value where the "
        "sample leaves the linear part (hold), so that the continuum is elastic there"),
    Key("elastic_fraction", Real(gt=0.0, lt=1.0), 0.6,
        "the linear part: the stages before the sample's q first exceeds this fraction of its "
        "peak, at least stages 0 and 1 (elastic_range = hold)"),
]
REGION_KEYS = [
    CELLS_SPEC,
    Key("mapping", Choice(("cell", "nearest", "sets")), "cell", "how quadrature points find their cell"),
    Key("drive", Choice(DRIVES), "local", "look-up by the point's accumulated γ or the sample's"),
    Key("by", Choice(("cell_centre", "point")), "cell_centre",
        "mapping = cell: locate the element centre or the point"),
    Key("sets", Table(what="table of cell -> list of element centres"), None,
        "mapping = sets: element centres per cell", optional=True),
] + UPSCALE[1:]

PROVIDERS = {
    "constant": [
        PROVIDER_NAME,
        Key("mu", MU, REQUIRED, "friction μ = −q/p at yield"),
        Key("beta", BETA, REQUIRED, "dilatancy β (> 0 dilative); 3G + Kμβ > 0 is required"),
        Key("drive", Choice(DRIVES), "global", "(no effect: the values are constant)"),
    ],
    "table": [
        PROVIDER_NAME,
        Key("gamma", Reals(Real(ge=0.0, le=10.0), increasing=True), None, "accumulated γ of the rows", optional=True),
        Key("mu", Reals(MU), None, "μ at each γ", optional=True),
        Key("beta", Reals(BETA), None, "β at each γ", optional=True),
        Key("file", Text(what="path"), None, "CSV file with columns gamma, mu, beta (instead of the lists)",
            optional=True),
        Key("drive", Choice(DRIVES), "local", "look-up by the point's accumulated γ or the sample's"),
    ],
    "dem": [
        PROVIDER_NAME,
        Key("run", Text(what="directory"), REQUIRED, "directory of a built-in DEM run (snapshot_NNNN.npz, run.json)"),
        Key("triaxial", Table(what="table [provider.triaxial]"), None,
            "run the DEM there first when it holds no finished run (keys below)", optional=True),
    ] + REGION_KEYS,
    "liggghts": [
        PROVIDER_NAME,
        Key("atoms", Texts(what="file pattern"), REQUIRED, "LIGGGHTS atom dumps (patterns with * and %, .gz)"),
        Key("contacts", Texts(what="file pattern"), REQUIRED, "local dumps of compute pair/gran/local"),
        Key("columns", Text(what="column map"), None, "keywords or id1=1,... of the contact dumps", optional=True),
        Key("units", Choice(("si", "cgs")), "si", "LIGGGHTS unit style"),
        Key("timestep_size", Real("s", gt=0.0, le=1.0), None, "LIGGGHTS time step", optional=True),
        Key("wall_contacts", Texts(what="file pattern"), None, "local dumps of compute wall/gran/local", optional=True),
        Key("wall_columns", Text(what="column map"), None, "keywords of compute wall/gran/local", optional=True),
        Key("wall_map", Text(what="mesh id map"), None, 'mesh id -> wall, e.g. "0=z-,1=z+"', optional=True),
    ] + REGION_KEYS,
    "live": [
        PROVIDER_NAME,
        Key("fallback", Table(what="table [provider.fallback]"), REQUIRED,
            "the provider of the points without a live cell (any provider table, e.g. constant)"),
        Key("engine", Choice(("builtin", "lammps")), "builtin",
            "grain-cell engine: the built-in DEM's periodic cell, or LAMMPS's (Debian's python3-lammps)"),
        Key("hot", Choice(("all", "region", "gamma")), "all",
            "elements with a live cell: all, those centred in the region, or those whose γ reached threshold"),
        Key("region_min", Reals(COORDINATE, length=3), None, "hot = region: lowest corner of the box", optional=True),
        Key("region_max", Reals(COORDINATE, length=3), None, "hot = region: highest corner of the box", optional=True),
        Key("threshold", Real(ge=0.0, le=10.0), None, "hot = gamma: accumulated γ that makes an element hot",
            optional=True),
        Key("particles", Integer(ge=MIN_CELL_PARTICLES, le=1_000_000), 300, "spheres per cell"),
        Key("d50", Real("m", gt=0.0, le=1.0), 1e-3, "median sphere diameter of the cells"),
        Key("seed", Integer(ge=0, le=2**32 - 1), 0, "seed of the packings (each cell's is (seed, element id))"),
        Key("compaction_friction", Real(ge=0.0, le=1.0), 0.0,
            "particle friction while a cell is compacted to its first mean stress (0: the densest packing)"),
        Key("inertial_number", Real(gt=0.0, le=1e-2), 1e-3, "inertial number of the cells' deviatoric drive"),
        Key("strain_measure", Choice(("log", "small")), "log",
            "the cells' increments: their own logarithmic ones, or the small-strain continuum's (F = I + ε)"),
        Key("beta_window", Integer(ge=1, le=50), 1, "increments a cell's β is taken over (its last ones)"),
        Key("max_halvings", Integer(ge=0, le=10), 3,
            "how often a cell without equilibrium is driven again in halves before it keeps its last μ, β"),
        Key("pair_damping", Choice(("reference", "pair")), "reference",
            "engine = lammps: contact dashpots per unit effective mass of two d50 spheres "
            "(gran/hooke/history), or every pair at the contact law's fraction of critical "
            "(pair_style granular, as the built-in engine)"),
        Key("ranks_per_cell", Integer(ge=1, le=4096), 1,
            "engine = lammps: MPI ranks that run each cell together (the run's rank count must be a multiple)"),
        Key("checkpoint", Text(what="directory"), None,
            "where the cells' accepted states are written at every accepted step (relative: in the run's "
            "output directory)", optional=True),
    ],
    "dic": [
        PROVIDER_NAME,
        Key("analysis", Text(what="directory"), REQUIRED, "the --out directory of granular-ms dic analyse"),
        Key("frame", Choice(("specimen", "dic")), "specimen", "DIC coordinates moved to the cylinder's frame, or kept"),
        Key("drive", Choice(DRIVES), "global", "look-up by the sample's γ (global) or the point's"),
    ],
}

#: Fewest spheres of a DEM sample: 4 per side of the box, so that each of the 8 octants (the
#: paper's unit cells) holds 2 × 2 × 2 spheres and a convex hull with an interior.
MIN_PARTICLES = 64

#: ``[provider.triaxial]``: the built-in DEM's triaxial test (``TriaxialConfig``); the
#: ``dem triaxial`` options are the same values.
DEM_TRIAXIAL = [
    Key("n_particles", Integer(ge=MIN_PARTICLES, le=10_000_000,
                               why="4 spheres per side, 2 x 2 x 2 per octant"), 1800, "number of spheres"),
    Key("confining", Real("Pa", gt=0.0, le=1e9), 170e3, "confining stress σ_c, a magnitude"),
    Key("axial_strain", Real(ge=0.0, le=0.5), 0.2, "final axial strain (compression; 0: consolidation only)"),
    Key("seed", Integer(ge=0, le=2**32 - 1), 0, "random seed of the packing"),
    Key("distribution", Choice(("uniform", "lognormal", "mono")), "uniform", "diameter distribution"),
    Key("d50", Real("m", gt=0.0, le=1.0), 1e-3, "median diameter"),
    Key("spread", Real(ge=0.0, lt=1.0), 1.0 / 3.0, "uniform: half-width / d50; lognormal: σ of ln d"),
    Key("aspect", Real(ge=0.1, le=10.0), 1.0, "initial height / width of the box"),
    Key("density", Real("kg/m^3", gt=0.0, le=1e5), 2650.0, "grain density"),
    Key("parameter_set", Choice(("andrade2011",)), "andrade2011", "named contact parameter set"),
    Key("kappa", Real(ge=10.0, le=1e7, why="overlaps are about d50 / kappa"), 1000.0,
        "stiffness scaling k = k̂ κ σ_c d50"),
    Key("dt_factor", Real(gt=0.0, le=0.5), 0.1, "time step as a fraction of sqrt(m_min / k_n)"),
    Key("inertial_number", Real(gt=0.0, le=0.01, why="quasi-static shearing needs I <= 1e-2"), 1e-3,
        "inertial number I = ε̇ d50 sqrt(ρ/σ_c) of the shearing"),
    Key("consolidation_inertial_number", Real(gt=0.0, le=0.1), 1e-2,
        "inertial number capping the wall speeds of the consolidation"),
    Key("consolidation_friction", Real(ge=0.0, le=2.0), 0.0, "particle friction during consolidation (0: densest)"),
    Key("local_damping_consolidation", Real(ge=0.0, lt=1.0), 0.7, "Cundall local damping during consolidation"),
    Key("local_damping_shear", Real(ge=0.0, lt=1.0), 0.1, "Cundall local damping while shearing"),
    Key("stress_tolerance", Real(gt=0.0, lt=1.0), 0.005, "relative wall-stress error that ends consolidation"),
    Key("unbalanced_tolerance", Real(gt=0.0, lt=1.0), 0.005, "unbalanced-force ratio that ends consolidation"),
    Key("compaction_stress_tolerance", Real(gt=0.0, lt=1.0), 0.01, "same, frictionless compaction"),
    Key("compaction_unbalanced_tolerance", Real(gt=0.0, lt=1.0), 0.02, "same, frictionless compaction"),
    Key("servo_gain", Real(gt=0.0, le=1.0), 0.1, "wall servo gain"),
    Key("servo_integral_steps", Real(ge=1.0, le=1e9), 1000.0, "integral time of the wall servo, steps"),
    Key("lateral_speed_factor", Real(gt=0.0, le=1000.0), 5.0, "lateral wall speed cap / axial wall speed"),
    Key("snapshot_spacing", Real(gt=0.0, le=0.5), 0.01, "axial strain between snapshots"),
    Key("block_steps", Integer(ge=1, le=10_000_000), 1000, "steps per compiled block"),
    Key("checkpoint_blocks", Integer(ge=1, le=10**9), 50, "consolidation blocks between checkpoints"),
    Key("max_consolidation_steps", Integer(ge=1, le=10**12), 2_000_000, "steps before consolidation gives up"),
    Key("probe_strain", Real(ge=0.0, lt=0.01, why="a probe must stay in the linear range"), 1e-4,
        "amplitude of the elastic probes of the consolidated packing (half of it checks linearity; 0: none)"),
]

TABLES = {"material": MATERIAL, "loading": LOADING, "solver": SOLVER, "output": OUTPUT}


# --------------------------------------------------------------------------- documentation


def _default(key: Key) -> str:
    from granular_ms.validation import toml_repr

    if key.default is REQUIRED:
        return "required"
    if key.default is None:
        return "—"
    return f"`{toml_repr(key.default)}`"


def _rows(keys) -> list[str]:
    rows = ["| key | type and range | default | meaning |", "|---|---|---|---|"]
    for k in keys:
        kind = describe(k.kind).replace("|", "\\|")
        why = getattr(k.kind, "why", "")
        meaning = k.doc + (f" ({why})" if why else "")
        rows.append(f"| `{k.name}` | {kind} | {_default(k)} | {meaning} |")
    return rows


def markdown() -> str:
    """``docs/configuration.md``: every key of every table."""
    out = [
        "# Run configuration",
        "",
        "<!-- generated by `python -m granular_ms.config_keys > docs/configuration.md`; edit "
        "granular_ms/config_keys.py instead -->",
        "",
        "A run configuration is a TOML file (`granular-ms triaxial CONFIG.toml`) with the tables",
        "`[mesh]`, `[material]`, `[loading]`, `[solver]` (optional), `[provider]` and `[output]`",
        "(optional). Units are SI; stresses are positive magnitudes. TOML types are enforced: a",
        "boolean is `true` or `false` without quotes, an integer has no decimal point, and a",
        "boolean is never a number. Every number must be finite and inside its range. Unknown",
        "tables and keys are refused. A bad value stops the run before anything is built or",
        "written, with one line naming the file, the table and the key, e.g.",
        "",
        "    small.toml: [loading] confining = 0: must be > 0 (Pa): a cohesionless cone has no strength"
        " without confinement",
        "",
        "Checks across keys:",
        "",
        "- `[mesh] size` must be smaller than the cylinder's diameter and height.",
        "- `[loading] schedule` holds `steps` values ending at `axial_strain`.",
        "- The constant and table providers: the well-posedness condition 3G + Kμβ > 0 of the",
        "  Drucker–Prager return map (its denominator), with K and G of `[material]`.",
        "- Every provider's answer is checked at every load step: μ and β finite, 0 ≤ μ < 3, and",
        "  3G + Kμβ > 0; a provider that answers otherwise stops the run with its name.",
        "- The problem size: the cells and dofs are counted from the mesh table without building",
        "  the mesh, and the memory this takes (measured figures in `granular_ms/estimate.py`) is",
        "  compared with the available memory (`MemAvailable` of /proc/meminfo). A run that cannot",
        "  fit is refused; `granular-ms triaxial --no-size-check` skips the check.",
        "",
    ]
    for kind, keys in MESH.items():
        out += [f"## `[mesh]` with `kind = \"{kind}\"`", ""] + _rows(keys) + [""]
    for name, keys in TABLES.items():
        out += [f"## `[{name}]`", ""] + _rows(keys) + [""]
    for name, keys in PROVIDERS.items():
        out += [f"## `[provider]` with `name = \"{name}\"`", ""] + _rows(keys) + [""]
    out += ["A plug-in provider's keys are passed to its factory unchecked, except that every",
            "number must be finite.", ""]
    out += ["## `[provider.triaxial]` (the built-in DEM; also the `dem triaxial` options)", "",
            f"A sample needs at least {MIN_PARTICLES} spheres (4 per side of the box, so that each",
            "octant holds 2 × 2 × 2). A consolidated packing whose mean coordination (contacts per",
            "sphere, wall contacts included) is below 3 is refused as not mechanically stable; a",
            "shearing whose inertial number exceeds 1e-2 or whose unbalanced-force ratio exceeds",
            "0.05 is flagged in run.json (`quasi_static: false`) and warned about.", ""]
    out += _rows(DEM_TRIAXIAL) + [""]
    out += ["## Command-line options", "",
            "The options of every command are checked when they are parsed, with the ranges above",
            "where an option sets a configuration key (`dem triaxial --particles` is `n_particles`,",
            "`--inertial-number` is `inertial_number`, ...); a bad value is argparse's one-line usage",
            "error, exit status 2, e.g.", "",
            "    granular-ms dem triaxial: error: argument --particles: n_particles = 3: must be >= 64:"
            " 4 spheres per side, 2 x 2 x 2 per octant",
            "",
            "`dem triaxial` also refuses a run whose estimated memory exceeds the available memory or",
            "whose estimated time exceeds 30 days (`--no-size-check` skips that), and writes",
            "`checkpoint.npz` at every snapshot, every 50 blocks of consolidation and, whatever the",
            "steps, after `--checkpoint-every` seconds of wall time (default 300) at the next block end.",
            "A checkpoint, snapshot or PIV file that is damaged, edited or holds NaN is refused with",
            "its name and the field; a NaN state is never restarted.", ""]
    return "\n".join(out)


if __name__ == "__main__":
    print(markdown(), end="")
