"""Compiled DEM kernels: contact forces, walls, servo and a block of velocity-Verlet steps.

Everything here is numba ``njit(cache=True)`` on structure-of-arrays state with fixed dtypes
(float64 positions/velocities, int64 indices), so that one compilation serves all runs.
Python calls :func:`run_block` for many steps at a time and touches the state only between
blocks.

Scalar parameters travel in one float64 vector ``prm`` indexed by the ``P_*`` constants.

Sign conventions: for a pair ``(i, j)`` the unit normal ``n`` points from ``i`` to ``j``;
``pair_force[p]`` is the total contact force **on i** (the force on j is its opposite).
The contact point is the middle of the overlap, ``x_i + (r_i - δ/2) n``; levers to it from the
two centres are used for the relative velocity and the torques, so that a rigid-body motion of
a contact produces no tangential slip. Walls ``k = 0..5`` are x−, x+, y−, y+, z−, z+; wall ``k``
is normal to axis ``k // 2``; ``wall_force[k]`` is the force the particles exert on it.
"""

from __future__ import annotations

import math

from numba import njit

from granular_ms.dem.neighbours import build_pairs

# Indices into the parameter vector ``prm``.
P_DT = 0  #: time step (s)
P_KN = 1  #: normal stiffness (N/m)
P_KT = 2  #: tangential stiffness (N/m)
P_MU = 3  #: particle friction coefficient
P_ZN = 4  #: normal damping, fraction of critical
P_ZT = 5  #: tangential damping, fraction of critical
P_KW = 6  #: wall normal stiffness (N/m)
P_ZW = 7  #: wall damping, fraction of critical
P_ALPHA = 8  #: local (Cundall) damping coefficient
P_SKIN = 9  #: neighbour-list skin (m)
P_GAIN = 10  #: servo gain (dimensionless, fraction of the force error removed per step)
P_VMAX = 11  #: servo wall speed limit (m/s)
P_WALLS = 12  #: 1.0 if the six walls interact with the particles, 0.0 otherwise
P_TI = 13  #: servo integral time in steps (0 = proportional only)
N_PRM = 14

#: Wall control modes.
WALL_VELOCITY = 0  #: moves at its prescribed velocity
WALL_SERVO = 1  #: velocity set every step to drive its normal stress to the target

# Counter slots.
C_REBUILDS = 0
C_STEPS = 1
N_COUNTERS = 2


@njit(cache=True, error_model="numpy", inline="always")
def contact_constants(prm):
    """``(k_n, k_t, μ, cn_fac, ct_fac)`` of the parameter vector ``prm``, in the form
    :func:`pair_contact` takes them (``cn_fac = 2 ζ_n sqrt(k_n)``, ``ct_fac = 2 ζ_t sqrt(k_t)``)."""
    kn = prm[P_KN]
    kt = prm[P_KT]
    return kn, kt, prm[P_MU], 2.0 * prm[P_ZN] * math.sqrt(kn), 2.0 * prm[P_ZT] * math.sqrt(kt)


@njit(cache=True, error_model="numpy", inline="always")
def pair_contact(dt_spring, p, i, j, d0, d1, d2, e0, e1, e2, vel, omega, radius, mass, spring,
                 pair_force, force, torque, kn, kt, mu, cn_fac, ct_fac):
    """The contact law of one sphere pair ``p = (i, j)``; returns True if they touch.

    ``d = (d0, d1, d2)`` is the branch vector from the centre of ``i`` to that of ``j`` (m)
    (an image of ``j`` in a periodic cell), ``e = (e0, e1, e2)`` a velocity added to the
    relative velocity of ``j`` with respect to ``i`` (m/s: zero between walls, the affine
    ``L d`` in a periodic cell, where ``vel`` holds the fluctuations). Writes the total force on
    ``i`` to ``pair_force[p]``, adds it (and its opposite on ``j``) to ``force``, adds the
    torques to ``torque`` and updates the tangential spring ``spring[p]`` (see
    :func:`compute_forces`). An open pair forgets its spring and leaves ``pair_force[p]``.
    ``cn_fac = 2 ζ_n sqrt(k_n)``, ``ct_fac = 2 ζ_t sqrt(k_t)``.
    """
    rs = radius[i] + radius[j]
    dist2 = d0 * d0 + d1 * d1 + d2 * d2
    if dist2 >= rs * rs:  # open: forget the spring (pair_force is read only for contacts)
        if spring[p, 0] != 0.0 or spring[p, 1] != 0.0 or spring[p, 2] != 0.0:
            spring[p, 0] = 0.0
            spring[p, 1] = 0.0
            spring[p, 2] = 0.0
        return False
    dist = math.sqrt(dist2)
    n0 = d0 / dist
    n1 = d1 / dist
    n2 = d2 / dist
    delta = rs - dist
    li = radius[i] - 0.5 * delta
    lj = radius[j] - 0.5 * delta
    # ω × n for both spheres
    wi0 = omega[i, 1] * n2 - omega[i, 2] * n1
    wi1 = omega[i, 2] * n0 - omega[i, 0] * n2
    wi2 = omega[i, 0] * n1 - omega[i, 1] * n0
    wj0 = omega[j, 1] * n2 - omega[j, 2] * n1
    wj1 = omega[j, 2] * n0 - omega[j, 0] * n2
    wj2 = omega[j, 0] * n1 - omega[j, 1] * n0
    # velocity of j's material point minus i's at the contact point (lever -lj n, +li n)
    vr0 = vel[j, 0] - lj * wj0 - vel[i, 0] - li * wi0 + e0
    vr1 = vel[j, 1] - lj * wj1 - vel[i, 1] - li * wi1 + e1
    vr2 = vel[j, 2] - lj * wj2 - vel[i, 2] - li * wi2 + e2
    vn = vr0 * n0 + vr1 * n1 + vr2 * n2  # > 0 separating
    vt0 = vr0 - vn * n0
    vt1 = vr1 - vn * n1
    vt2 = vr2 - vn * n2
    sqm = math.sqrt(mass[i] * mass[j] / (mass[i] + mass[j]))  # sqrt of the reduced mass
    fn = kn * delta - cn_fac * sqm * vn  # repulsive magnitude
    # Tangential spring: carry into the current contact frame (tilt by projection,
    # twist by the mean spin about n), keeping its magnitude, then increment.
    s0 = spring[p, 0]
    s1 = spring[p, 1]
    s2 = spring[p, 2]
    mag2 = s0 * s0 + s1 * s1 + s2 * s2
    if mag2 > 0.0:
        sn = s0 * n0 + s1 * n1 + s2 * n2
        s0 -= sn * n0
        s1 -= sn * n1
        s2 -= sn * n2
        th = 0.5 * ((omega[i, 0] + omega[j, 0]) * n0 + (omega[i, 1] + omega[j, 1]) * n1
                    + (omega[i, 2] + omega[j, 2]) * n2) * dt_spring
        if th != 0.0:
            if abs(th) < 1e-4:  # series exact to round-off, cheaper than cos/sin
                t2 = th * th
                c = 1.0 - 0.5 * t2
                s = th * (1.0 - t2 / 6.0)
            else:
                c = math.cos(th)
                s = math.sin(th)
            x0 = n1 * s2 - n2 * s1
            x1 = n2 * s0 - n0 * s2
            x2 = n0 * s1 - n1 * s0
            s0, s1, s2 = c * s0 + s * x0, c * s1 + s * x1, c * s2 + s * x2
        new2 = s0 * s0 + s1 * s1 + s2 * s2
        if new2 > 0.0:
            sc = math.sqrt(mag2 / new2)
            s0 *= sc
            s1 *= sc
            s2 *= sc
    s0 += vt0 * dt_spring
    s1 += vt1 * dt_spring
    s2 += vt2 * dt_spring
    ct = ct_fac * sqm
    ft0 = kt * s0 + ct * vt0
    ft1 = kt * s1 + ct * vt1
    ft2 = kt * s2 + ct * vt2
    ft2n = ft0 * ft0 + ft1 * ft1 + ft2 * ft2
    fmax = mu * fn if fn > 0.0 else 0.0
    if ft2n > fmax * fmax:  # sliding: force on the cone, spring consistent, no dashpot
        if ft2n > 0.0:
            sc = fmax / math.sqrt(ft2n)
        else:
            sc = 0.0
        ft0 *= sc
        ft1 *= sc
        ft2 *= sc
        s0 = ft0 / kt
        s1 = ft1 / kt
        s2 = ft2 / kt
    spring[p, 0] = s0
    spring[p, 1] = s1
    spring[p, 2] = s2
    f0 = -fn * n0 + ft0
    f1 = -fn * n1 + ft1
    f2 = -fn * n2 + ft2
    pair_force[p, 0] = f0
    pair_force[p, 1] = f1
    pair_force[p, 2] = f2
    force[i, 0] += f0
    force[i, 1] += f1
    force[i, 2] += f2
    force[j, 0] -= f0
    force[j, 1] -= f1
    force[j, 2] -= f2
    # torque on i: (li n) × ft; on j: (-lj n) × (-ft) = lj n × ft
    t0 = n1 * ft2 - n2 * ft1
    t1 = n2 * ft0 - n0 * ft2
    t2 = n0 * ft1 - n1 * ft0
    torque[i, 0] += li * t0
    torque[i, 1] += li * t1
    torque[i, 2] += li * t2
    torque[j, 0] += lj * t0
    torque[j, 1] += lj * t1
    torque[j, 2] += lj * t2
    return True


@njit(cache=True, error_model="numpy")
def compute_forces(dt_spring, pos, vel, omega, radius, mass, pair_i, pair_j, spring, pair_force,
                   wall_pos, wall_vel, wall_fn, wall_force, wall_nc, force, torque, prm):
    """Contact forces and torques at the current positions.

    ``dt_spring`` is the time over which the tangential springs are incremented by the
    relative tangential velocity (the step, or 0 for a fresh evaluation that must not change
    them). Fills ``force``, ``torque`` (n, 3), ``pair_force`` (q, 3) (rows of open pairs are
    left as they were: read it for contacts only), ``wall_fn`` (n, 6) normal
    force magnitude of each particle–wall contact (0 if none), ``wall_force`` (6, 3) and
    ``wall_nc`` (6,) contact counts per wall; updates ``spring`` (q, 3).
    """
    n = pos.shape[0]
    kn, kt, mu, cn_fac, ct_fac = contact_constants(prm)
    for i in range(n):
        for a in range(3):
            force[i, a] = 0.0
            torque[i, a] = 0.0
    for p in range(pair_i.shape[0]):
        i = pair_i[p]
        j = pair_j[p]
        d0 = pos[j, 0] - pos[i, 0]
        d1 = pos[j, 1] - pos[i, 1]
        d2 = pos[j, 2] - pos[i, 2]
        pair_contact(dt_spring, p, i, j, d0, d1, d2, 0.0, 0.0, 0.0, vel, omega, radius, mass,
                     spring, pair_force, force, torque, kn, kt, mu, cn_fac, ct_fac)

    for k in range(6):
        wall_nc[k] = 0
        for a in range(3):
            wall_force[k, a] = 0.0
    if prm[P_WALLS] > 0.0:
        kw = prm[P_KW]
        zw = prm[P_ZW]
        for i in range(n):
            r = radius[i]
            cw = 2.0 * zw * math.sqrt(kw * mass[i])
            for a in range(3):
                x = pos[i, a]
                k = 2 * a
                gap = x - wall_pos[k]  # lower wall, normal to it -e_a
                if gap < r:
                    fn = kw * (r - gap) - cw * (vel[i, a] - wall_vel[k])
                    force[i, a] += fn
                    wall_force[k, a] -= fn
                    wall_fn[i, k] = fn
                    wall_nc[k] += 1
                else:
                    wall_fn[i, k] = 0.0
                k = 2 * a + 1
                gap = wall_pos[k] - x  # upper wall, normal to it +e_a
                if gap < r:
                    fn = kw * (r - gap) - cw * (wall_vel[k] - vel[i, a])
                    force[i, a] -= fn
                    wall_force[k, a] += fn
                    wall_fn[i, k] = fn
                    wall_nc[k] += 1
                else:
                    wall_fn[i, k] = 0.0


@njit(cache=True, error_model="numpy")
def wall_push(k, wall_pos, wall_force):
    """Outward normal force on wall ``k`` (N, > 0 when the sample pushes it) and its area (m²)."""
    a = k // 2
    b = (a + 1) % 3
    c = (a + 2) % 3
    area = (wall_pos[2 * b + 1] - wall_pos[2 * b]) * (wall_pos[2 * c + 1] - wall_pos[2 * c])
    sgn = 1.0 if k % 2 == 1 else -1.0
    return sgn * wall_force[k, a], area


@njit(cache=True, error_model="numpy")
def servo(wall_pos, wall_vel, wall_mode, wall_target, wall_force, wall_nc, wall_int, prm):
    """Set the velocity of each servo wall from its force error (proportional-integral).

    Wall ``k`` moves outward at ``g (e_k + I_k / T_I) / (k_wall max(N_k, 1) Δt)``, clipped to
    ``vmax``: ``e_k = P_k - σ_k A_k`` the force error (``P_k`` its outward push, ``σ_k`` the
    target compressive stress > 0, ``A_k`` its area), ``I_k`` the sum of the errors of past
    steps (``wall_int``, frozen while the speed is clipped), ``T_I`` the integral time in steps,
    ``N_k`` its contact count, ``g`` the gain (the fraction of the force error one step would
    remove if the wall contacts were the only compliance). The integral part removes the
    steady lag of a wall that has to keep moving (a dilating sample).
    """
    gain = prm[P_GAIN]
    vmax = prm[P_VMAX]
    kw = prm[P_KW]
    dt = prm[P_DT]
    ti = prm[P_TI]
    for k in range(6):
        if wall_mode[k] != WALL_SERVO:
            continue
        push, area = wall_push(k, wall_pos, wall_force)
        err = push - wall_target[k] * area
        nc = wall_nc[k] if wall_nc[k] > 0 else 1
        scale = gain / (kw * nc * dt)
        v = err
        if ti > 0.0:
            v += (wall_int[k] + err) / ti
        v *= scale
        if v > vmax:
            v = vmax
        elif v < -vmax:
            v = -vmax
        elif ti > 0.0:
            wall_int[k] += err
        wall_vel[k] = v if k % 2 == 1 else -v


@njit(cache=True, error_model="numpy", inline="always")
def _local_damping(f, v, alpha):
    """Cundall's ``f - α |f| sign(v)`` written without branches: ``f (1 - α sign(f v))``."""
    fv = f * v
    return f * (1.0 - alpha * ((fv > 0.0) - (fv < 0.0)))


@njit(cache=True, error_model="numpy")
def run_block(nsteps, pos, vel, omega, force, torque, radius, mass, inv_mass, inv_inertia,
              pos_nb, pair_i, pair_j, spring, pair_force, wall_pos, wall_vel, wall_mode,
              wall_target, wall_force, wall_nc, wall_fn, wall_int, prm, counters):
    """``nsteps`` velocity-Verlet steps; returns the (possibly rebuilt) pair arrays.

    On entry ``force``/``torque`` must hold the forces at the current positions (as left by the
    previous block or by :func:`compute_forces`). Each step: half kick, drift of particles and
    walls, neighbour rebuild if some particle moved more than ``skin/2`` since the last build,
    forces, half kick, servo. Local damping, if on, acts in both half kicks on each component
    as ``-α |F| sign(v)`` (forces and torques). Particles with ``inv_mass = 0`` keep their
    velocity (prescribed motion).

    Returns ``(pair_i, pair_j, spring, pair_force)``.
    """
    n = pos.shape[0]
    dt = prm[P_DT]
    half = 0.5 * dt
    alpha = prm[P_ALPHA]
    skin = prm[P_SKIN]
    lim2 = 0.25 * skin * skin
    for _ in range(nsteps):
        maxd2 = 0.0
        for i in range(n):
            im = inv_mass[i]
            ii = inv_inertia[i]
            d2 = 0.0
            for a in range(3):
                f = force[i, a]
                t = torque[i, a]
                if alpha > 0.0:
                    f = _local_damping(f, vel[i, a], alpha)
                    t = _local_damping(t, omega[i, a], alpha)
                vel[i, a] += half * f * im
                omega[i, a] += half * t * ii
                pos[i, a] += dt * vel[i, a]
                d = pos[i, a] - pos_nb[i, a]
                d2 += d * d
            if d2 > maxd2:
                maxd2 = d2
        for k in range(6):
            wall_pos[k] += dt * wall_vel[k]
        if maxd2 > lim2:
            pair_i, pair_j, spring, pair_force = build_pairs(pos, radius, skin, pair_i, pair_j, spring)
            for i in range(n):
                for a in range(3):
                    pos_nb[i, a] = pos[i, a]
            counters[C_REBUILDS] += 1
        compute_forces(dt, pos, vel, omega, radius, mass, pair_i, pair_j, spring, pair_force,
                       wall_pos, wall_vel, wall_fn, wall_force, wall_nc, force, torque, prm)
        for i in range(n):
            im = inv_mass[i]
            ii = inv_inertia[i]
            for a in range(3):
                f = force[i, a]
                t = torque[i, a]
                if alpha > 0.0:
                    f = _local_damping(f, vel[i, a], alpha)
                    t = _local_damping(t, omega[i, a], alpha)
                vel[i, a] += half * f * im
                omega[i, a] += half * t * ii
        servo(wall_pos, wall_vel, wall_mode, wall_target, wall_force, wall_nc, wall_int, prm)
        counters[C_STEPS] += 1
    return pair_i, pair_j, spring, pair_force


__all__ = [
    "C_REBUILDS",
    "C_STEPS",
    "N_COUNTERS",
    "N_PRM",
    "P_ALPHA",
    "P_DT",
    "P_GAIN",
    "P_KN",
    "P_KT",
    "P_KW",
    "P_MU",
    "P_SKIN",
    "P_TI",
    "P_VMAX",
    "P_WALLS",
    "P_ZN",
    "P_ZT",
    "P_ZW",
    "WALL_SERVO",
    "WALL_VELOCITY",
    "compute_forces",
    "pair_contact",
    "run_block",
    "servo",
    "wall_push",
]
