"""Compiled kernels of the triply periodic grain cell: neighbour pairs, forces, stepping, servo.

The cell is the parallelepiped spanned by the columns of the cell matrix ``h`` (3×3, m). A
particle is stored by its scaled coordinates ``s`` (in [0, 1)³; Cartesian ``x = h s``) and its
**fluctuation** velocity ``v`` (m/s), the velocity relative to the affine field ``L x`` of the
imposed velocity gradient ``L`` (1/s); angular velocities ``ω`` are absolute. One step
(velocity Verlet, the homogeneous-deformation equations of motion):

1. half kick ``v += ½Δt (F/m − L v)`` (the ``−L v`` term keeps ``v`` the peculiar velocity of a
   homogeneously deforming cell; local damping, if on, acts on ``F`` against ``v``), and
   ``ω += ½Δt T/I``;
2. cell ``h ← exp(L Δt) h`` (a Taylor series exact to round-off at these ``‖L Δt‖``), so that
   ``det h`` grows by ``exp(tr L Δt)`` exactly;
3. drift ``s += Δt h_m⁻¹ v`` with ``h_m`` the mid-step cell, then ``s`` wrapped into [0, 1);
   so with no forces a particle keeps its ``s`` and moves with the cell, ``x = h h₀⁻¹ x₀``;
4. neighbour rebuild when the pair distances may have changed by more than the skin since the
   last build (twice the largest fluctuation displacement plus ``‖h h_nb⁻¹ − I‖_F`` times the
   cut-off distance);
5. forces: the branch vector of a pair ``(i, j)`` is ``d = h (Δs − round(Δs))``, ``Δs = s_j −
   s_i`` (the nearest periodic image, unique while the cut-off is below half the cell's
   smallest width), the relative velocity adds the affine ``L d``; the contact law is the one
   of the walled engine (:func:`granular_ms.dem.kernels.pair_contact`);
6. half kick; servo of the volumetric rate.

The **contact virial** ``W = Σ_c f_i ⊗ d`` (N·m; ``f_i`` the force on ``i``, ``d`` from ``i`` to
``j``) is summed with the forces; ``W / V`` is the Love–Weber stress, tension positive
(compression negative, as the whole project).

**Servo** (vector ``servo``, ``S_*`` indices): with ``S_ON`` set the volumetric strain rate
``ε̇_v = tr L`` is chosen each step from the error ``e = p* − p`` of the contact mean stress
``p = tr W / 3V``: ``ε̇_v = g (e + Σe / T_I) / (K_a Δt)``, clipped to ``±S_RATE_MAX``, where
``K_a = k_n Σ_c |d|² / 9V`` is the affine bulk stiffness of the contact network (the stiffness
an affine volume change meets at once), ``g`` the gain (fraction of the error one step would
remove if the response were affine) and ``T_I`` the integral time in steps (0: proportional
only; the sum is frozen while the rate is clipped). Without contacts the rate is
``S_RATE_MAX`` towards the target. The deviatoric part of ``L`` is given.

In the mode ``SERVO_AXES`` (isotropic compression to an isotropic stress), ``L`` is symmetric
and each component ``L_ab = L_ba`` follows the same law from the error ``p* δ_ab − σ_ab`` of
the stress component, with the affine stiffness of that strain alone: ``(9/5) K_a`` for a
normal component, ``(6/5) K_a`` for a shear one (the means of ``n_a⁴`` and ``n_a² n_b²`` over
isotropic directions are 1/5 and 1/15), so that the cell's shape adapts until the stress is
isotropic.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from granular_ms.dem.neighbours import bin_members, carry_springs, sort_segments

from granular_ms.dem.kernels import P_ALPHA, P_DT, P_KN, P_SKIN, _local_damping, contact_constants, pair_contact

# Servo vector slots.
S_RATE_V = 0  #: current volumetric strain rate tr L (1/s)
S_INT = 1  #: sum of the past errors p* − p (Pa, one term per step)
S_P_TARGET = 2  #: target mean stress p* (Pa, negative in compression)
S_GAIN = 3  #: gain g (dimensionless)
S_TI = 4  #: integral time T_I (steps; 0 = proportional only)
S_RATE_MAX = 5  #: largest |ε̇_v| (1/s)
S_ON = 6  #: SERVO_OFF, SERVO_MEAN or SERVO_AXES
S_RATE_AXES = 7  #: slots 7..12: rates L_xx, L_yy, L_zz, L_yz, L_xz, L_xy of SERVO_AXES (1/s)
S_INT_AXES = 13  #: slots 13..18: sums of the errors p* δ_ab − σ_ab of SERVO_AXES (Pa)
N_SERVO = 19

#: Index pairs of the six components of a symmetric tensor, in the servo's slot order.
VOIGT = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))

#: Servo modes (``servo[S_ON]``).
SERVO_OFF = 0.0  #: L held as set (l_dev + S_RATE_V / 3 δ)
SERVO_MEAN = 1.0  #: tr L from the mean-stress error, dev L = l_dev
SERVO_AXES = 2.0  #: L symmetric, each L_ab from the error of σ_ab against p* δ_ab (isotropic stress)

# Statistics slots (of the last step, or extremes over the last block).
T_P = 0  #: contact mean stress p at the last step (Pa)
T_NC = 1  #: contacts at the last step
T_KA = 2  #: affine bulk stiffness K_a at the last step (Pa)
T_PMIN = 3  #: least p over the block (Pa)
T_PMAX = 4  #: largest p over the block (Pa)
T_RATEMAX = 5  #: largest |ε̇_v| over the block (1/s)
T_WIDTH = 6  #: smallest width of the cell at the last rebuild (m)
T_CUT = 7  #: neighbour cut-off distance 2 r_max + skin (m)
N_STATS = 8

# Counter slots.
C_REBUILDS = 0
C_STEPS = 1
C_TOO_THIN = 2  #: set when the cell became narrower than twice the cut-off (the block stops)
N_COUNTERS = 3


@njit(cache=True, error_model="numpy")
def cell_widths(h):
    """Distances (m) between the three pairs of opposite faces of the cell ``h``, shape (3,)."""
    vol = abs(np.linalg.det(h))
    w = np.empty(3)
    for a in range(3):
        b = (a + 1) % 3
        c = (a + 2) % 3
        x0 = h[1, b] * h[2, c] - h[2, b] * h[1, c]
        x1 = h[2, b] * h[0, c] - h[0, b] * h[2, c]
        x2 = h[0, b] * h[1, c] - h[1, b] * h[0, c]
        w[a] = vol / math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    return w


@njit(cache=True, error_model="numpy", inline="always")
def nearest_branch(s, h, i, j):
    """Branch vector (m) from sphere ``i`` to the nearest periodic image of ``j``: the
    difference of their fractional coordinates ``s`` wrapped into [-1/2, 1/2), mapped by ``h``."""
    u0 = s[j, 0] - s[i, 0]
    u1 = s[j, 1] - s[i, 1]
    u2 = s[j, 2] - s[i, 2]
    u0 -= math.floor(u0 + 0.5)
    u1 -= math.floor(u1 + 0.5)
    u2 -= math.floor(u2 + 0.5)
    return (h[0, 0] * u0 + h[0, 1] * u1 + h[0, 2] * u2,
            h[1, 0] * u0 + h[1, 1] * u1 + h[1, 2] * u2,
            h[2, 0] * u0 + h[2, 1] * u1 + h[2, 2] * u2)


@njit(cache=True, error_model="numpy")
def _offsets(nc):
    """Distinct bin offsets along an axis of ``nc`` bins (each neighbour bin once, periodic)."""
    if nc >= 3:
        return np.array([-1, 0, 1], dtype=np.int64)
    if nc == 2:
        return np.array([0, 1], dtype=np.int64)
    return np.array([0], dtype=np.int64)


@njit(cache=True, error_model="numpy")
def _sweep(fill, s, h, radius, skin, cell, start, members, nb, per_i, put, pair_i, pair_j):
    n = s.shape[0]
    ox = _offsets(nb[0])
    oy = _offsets(nb[1])
    oz = _offsets(nb[2])
    for i in range(n):
        c = cell[i]
        cz = c % nb[2]
        cy = (c // nb[2]) % nb[1]
        cx = c // (nb[2] * nb[1])
        ri = radius[i] + skin
        for dx in ox:
            ax = (cx + dx) % nb[0]
            for dy in oy:
                ay = (cy + dy) % nb[1]
                for dz in oz:
                    az = (cz + dz) % nb[2]
                    cc = (ax * nb[1] + ay) * nb[2] + az
                    for m in range(start[cc], start[cc + 1]):
                        j = members[m]
                        if j <= i:
                            continue
                        d0, d1, d2 = nearest_branch(s, h, i, j)
                        cut = ri + radius[j]
                        if d0 * d0 + d1 * d1 + d2 * d2 < cut * cut:
                            if fill:
                                pair_i[put[i]] = i
                                pair_j[put[i]] = j
                                put[i] += 1
                            else:
                                per_i[i + 1] += 1


@njit(cache=True, error_model="numpy")
def build_periodic_pairs(s, h, radius, skin, old_i, old_j, old_spring):
    """Half neighbour list of the periodic cell, with the springs of persisting pairs carried.

    Every pair ``i < j`` whose nearest-image gap is below ``skin`` (m), found with a grid of
    bins in scaled coordinates: along axis ``a`` there are ``⌊w_a / c⌋`` bins, ``w_a`` the
    cell's width across that axis and ``c = 2 r_max + skin``, so that any pair closer than
    ``c`` lies in neighbouring bins however sheared the cell is. ``old_i``, ``old_j`` (sorted
    by ``(i, j)``) and ``old_spring`` (p, 3) are the previous list. Returns ``(pair_i, pair_j,
    spring, pair_force, width, cut)``: the sorted new list, its springs, a zeroed force
    buffer, the smallest cell width and ``c`` (m). The caller must refuse a cell with
    ``width < 2 c`` (the nearest image would not be unique).
    """
    n = s.shape[0]
    rmax = 0.0
    for i in range(n):
        if radius[i] > rmax:
            rmax = radius[i]
    cut = 2.0 * rmax + skin
    w = cell_widths(h)
    nb = np.empty(3, dtype=np.int64)
    for a in range(3):
        nb[a] = max(1, min(int(w[a] / cut), 1024))
    while nb[0] * nb[1] * nb[2] > 4 * n + 64:
        for a in range(3):
            nb[a] = max(1, nb[a] // 2)
    ncell = nb[0] * nb[1] * nb[2]
    cell = np.empty(n, dtype=np.int64)
    count = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        c = 0
        for a in range(3):
            k = int(s[i, a] * nb[a])
            if k < 0:
                k = 0
            elif k >= nb[a]:
                k = nb[a] - 1
            c = c * nb[a] + k
        cell[i] = c
        count[c + 1] += 1
    start, members = bin_members(cell, count)
    per_i = np.zeros(n + 1, dtype=np.int64)
    dummy = np.empty(0, dtype=np.int64)
    _sweep(False, s, h, radius, skin, cell, start, members, nb, per_i, dummy, dummy, dummy)
    offs = np.cumsum(per_i)
    total = offs[n]
    pair_i = np.empty(total, dtype=np.int64)
    pair_j = np.empty(total, dtype=np.int64)
    put = offs[:-1].copy()
    _sweep(True, s, h, radius, skin, cell, start, members, nb, per_i, put, pair_i, pair_j)
    sort_segments(offs, pair_j)
    spring = carry_springs(pair_i, pair_j, old_i, old_j, old_spring)
    pair_force = np.zeros((total, 3))
    return pair_i, pair_j, spring, pair_force, min(w[0], min(w[1], w[2])), cut


@njit(cache=True, error_model="numpy")
def periodic_forces(dt_spring, s, h, L, vel, omega, radius, mass, pair_i, pair_j, spring,
                    pair_force, pair_branch, pair_touch, force, torque, virial, prm):
    """Contact forces, torques and the contact virial of the periodic cell.

    ``L`` (3, 3) is the velocity gradient (1/s), ``vel`` the fluctuation velocities.
    Fills ``force``, ``torque`` (n, 3), ``pair_force`` (forces on ``i`` of touching pairs),
    ``pair_branch`` (q, 3) nearest-image branch vectors (m) of all pairs, ``pair_touch`` (q,)
    1 for touching pairs, ``virial`` (3, 3) ``Σ f_i ⊗ d`` (N·m); updates the springs.
    Returns ``(contacts, Σ |d|²)`` over the touching pairs.
    """
    n = s.shape[0]
    kn, kt, mu, cn_fac, ct_fac = contact_constants(prm)
    for i in range(n):
        for a in range(3):
            force[i, a] = 0.0
            torque[i, a] = 0.0
    for a in range(3):
        for b in range(3):
            virial[a, b] = 0.0
    nc = 0
    sum_d2 = 0.0
    for p in range(pair_i.shape[0]):
        i = pair_i[p]
        j = pair_j[p]
        d0, d1, d2 = nearest_branch(s, h, i, j)
        pair_branch[p, 0] = d0
        pair_branch[p, 1] = d1
        pair_branch[p, 2] = d2
        e0 = L[0, 0] * d0 + L[0, 1] * d1 + L[0, 2] * d2
        e1 = L[1, 0] * d0 + L[1, 1] * d1 + L[1, 2] * d2
        e2 = L[2, 0] * d0 + L[2, 1] * d1 + L[2, 2] * d2
        if pair_contact(dt_spring, p, i, j, d0, d1, d2, e0, e1, e2, vel, omega, radius, mass,
                        spring, pair_force, force, torque, kn, kt, mu, cn_fac, ct_fac):
            pair_touch[p] = 1
            nc += 1
            sum_d2 += d0 * d0 + d1 * d1 + d2 * d2
            f0 = pair_force[p, 0]
            f1 = pair_force[p, 1]
            f2 = pair_force[p, 2]
            virial[0, 0] += f0 * d0
            virial[0, 1] += f0 * d1
            virial[0, 2] += f0 * d2
            virial[1, 0] += f1 * d0
            virial[1, 1] += f1 * d1
            virial[1, 2] += f1 * d2
            virial[2, 0] += f2 * d0
            virial[2, 1] += f2 * d1
            virial[2, 2] += f2 * d2
        else:
            pair_touch[p] = 0
    return nc, sum_d2


@njit(cache=True, inline="always")
def _half_kick(force, torque, vel, omega, inv_mass, inv_inertia, L, alpha, half):
    """Half a kick of the fluctuation velocities, ``dv = (F/m − L v) dt/2`` (``half`` = dt/2),
    and of the spins, with Cundall's local damping ``alpha``."""
    for i in range(vel.shape[0]):
        im = inv_mass[i]
        ii = inv_inertia[i]
        v0 = vel[i, 0]
        v1 = vel[i, 1]
        v2 = vel[i, 2]
        for a in range(3):
            f = force[i, a]
            t = torque[i, a]
            if alpha > 0.0:
                f = _local_damping(f, vel[i, a], alpha)
                t = _local_damping(t, omega[i, a], alpha)
            lv = L[a, 0] * v0 + L[a, 1] * v1 + L[a, 2] * v2
            vel[i, a] += half * (f * im - lv)
            omega[i, a] += half * t * ii


@njit(cache=True, error_model="numpy")
def cell_propagator(L, dt):
    """``exp(L Δt)`` (3, 3) by its Taylor series to the 8th power (round-off for ‖L Δt‖ < 1e-2)."""
    a = L * dt
    e = np.eye(3)
    for k in range(8, 0, -1):
        e = np.eye(3) + (a @ e) / k
    return e


@njit(cache=True, error_model="numpy")
def servo_rate(servo, slot, err, k_affine, dt):
    """A strain rate of the pressure servo (see the module docstring) from the stress error
    ``err`` = target − stress (Pa) and the stiffness ``k_affine`` (Pa); updates the error sum
    ``servo[slot]``."""
    vmax = servo[S_RATE_MAX]
    if k_affine <= 0.0:
        return vmax if err > 0.0 else -vmax
    ti = servo[S_TI]
    v = err
    if ti > 0.0:
        v += (servo[slot] + err) / ti
    v *= servo[S_GAIN] / (k_affine * dt)
    if v > vmax:
        return vmax
    if v < -vmax:
        return -vmax
    if ti > 0.0:
        servo[slot] += err
    return v


@njit(cache=True, error_model="numpy")
def velocity_gradient(l_dev, servo, L):
    """Fill ``L`` (3, 3) from the deviatoric part and the servo state."""
    if servo[S_ON] == SERVO_AXES:
        for k in range(6):
            a, b = VOIGT[k]
            L[a, b] = servo[S_RATE_AXES + k]
            L[b, a] = servo[S_RATE_AXES + k]
        return
    rate_v = servo[S_RATE_V]
    for a in range(3):
        for b in range(3):
            L[a, b] = l_dev[a, b]
        L[a, a] += rate_v / 3.0


@njit(cache=True, error_model="numpy")
def run_periodic_block(nsteps, s, vel, omega, force, torque, radius, mass, inv_mass, inv_inertia,
                       disp_nb, h, h_nb, l_dev, servo, pair_i, pair_j, spring, pair_force,
                       pair_branch, pair_touch, virial, prm, counters, stats):
    """``nsteps`` steps of the periodic cell (see the module docstring).

    On entry ``force``, ``torque`` and ``virial`` hold the values at the current state. ``h``
    and ``h_nb`` (the cell at the last neighbour build) are updated in place; ``l_dev`` is the
    deviatoric part of ``L`` (1/s), ``tr L = servo[S_RATE_V]``. Returns the (possibly rebuilt)
    ``(pair_i, pair_j, spring, pair_force, pair_branch, pair_touch)``. Stops early, with
    ``counters[C_TOO_THIN]`` set, if the cell becomes narrower than twice the cut-off.
    """
    n = s.shape[0]
    dt = prm[P_DT]
    half = 0.5 * dt
    alpha = prm[P_ALPHA]
    skin = prm[P_SKIN]
    kn = prm[P_KN]
    L = np.empty((3, 3))
    hm = np.empty((3, 3))
    stats[T_PMIN] = np.inf
    stats[T_PMAX] = -np.inf
    stats[T_RATEMAX] = 0.0
    for _ in range(nsteps):
        velocity_gradient(l_dev, servo, L)
        rate_v = L[0, 0] + L[1, 1] + L[2, 2]
        if abs(rate_v) > stats[T_RATEMAX]:
            stats[T_RATEMAX] = abs(rate_v)
        _half_kick(force, torque, vel, omega, inv_mass, inv_inertia, L, alpha, half)
        # the cell, then the drift in scaled coordinates with the mid-step cell
        h_new = cell_propagator(L, dt) @ h
        for a in range(3):
            for b in range(3):
                hm[a, b] = 0.5 * (h[a, b] + h_new[a, b])
        hmi = np.linalg.inv(hm)
        for a in range(3):
            for b in range(3):
                h[a, b] = h_new[a, b]
        maxd2 = 0.0
        for i in range(n):
            v0 = vel[i, 0]
            v1 = vel[i, 1]
            v2 = vel[i, 2]
            d2 = 0.0
            for a in range(3):
                x = s[i, a] + dt * (hmi[a, 0] * v0 + hmi[a, 1] * v1 + hmi[a, 2] * v2)
                s[i, a] = x - math.floor(x)
                if s[i, a] >= 1.0:  # x just below an integer rounds up
                    s[i, a] = 0.0
                disp_nb[i, a] += dt * vel[i, a]
                d2 += disp_nb[i, a] * disp_nb[i, a]
            if d2 > maxd2:
                maxd2 = d2
        # rebuild when pair distances may have changed by more than the skin
        rel = h @ np.linalg.inv(h_nb)
        aff2 = 0.0
        for a in range(3):
            rel[a, a] -= 1.0
            for b in range(3):
                aff2 += rel[a, b] * rel[a, b]
        if 2.0 * math.sqrt(maxd2) + math.sqrt(aff2) * stats[T_CUT] > skin:
            pair_i, pair_j, spring, pair_force, width, cut = build_periodic_pairs(
                s, h, radius, skin, pair_i, pair_j, spring)
            pair_branch = np.zeros((pair_i.shape[0], 3))
            pair_touch = np.zeros(pair_i.shape[0], dtype=np.int64)
            stats[T_WIDTH] = width
            stats[T_CUT] = cut
            for i in range(n):
                for a in range(3):
                    disp_nb[i, a] = 0.0
            for a in range(3):
                for b in range(3):
                    h_nb[a, b] = h[a, b]
            counters[C_REBUILDS] += 1
            if width < 2.0 * cut:
                counters[C_TOO_THIN] = 1
                return pair_i, pair_j, spring, pair_force, pair_branch, pair_touch
        nc, sum_d2 = periodic_forces(dt, s, h, L, vel, omega, radius, mass, pair_i, pair_j, spring,
                                     pair_force, pair_branch, pair_touch, force, torque, virial, prm)
        _half_kick(force, torque, vel, omega, inv_mass, inv_inertia, L, alpha, half)
        vol = abs(np.linalg.det(h))
        p = (virial[0, 0] + virial[1, 1] + virial[2, 2]) / (3.0 * vol)
        k_affine = kn * sum_d2 / (9.0 * vol)
        stats[T_P] = p
        stats[T_NC] = nc
        stats[T_KA] = k_affine
        if p < stats[T_PMIN]:
            stats[T_PMIN] = p
        if p > stats[T_PMAX]:
            stats[T_PMAX] = p
        if servo[S_ON] == SERVO_MEAN:
            servo[S_RATE_V] = servo_rate(servo, S_INT, servo[S_P_TARGET] - p, k_affine, dt)
        elif servo[S_ON] == SERVO_AXES:
            for k in range(6):
                a, b = VOIGT[k]
                target = servo[S_P_TARGET] if a == b else 0.0
                sab = 0.5 * (virial[a, b] + virial[b, a]) / vol
                servo[S_RATE_AXES + k] = servo_rate(servo, S_INT_AXES + k, target - sab,
                                                    (1.8 if a == b else 1.2) * k_affine, dt)
        counters[C_STEPS] += 1
    return pair_i, pair_j, spring, pair_force, pair_branch, pair_touch


__all__ = [
    "C_REBUILDS", "C_STEPS", "C_TOO_THIN", "N_COUNTERS", "N_SERVO", "N_STATS",
    "SERVO_AXES", "SERVO_MEAN", "SERVO_OFF", "S_GAIN", "S_INT", "S_INT_AXES", "S_ON",
    "S_P_TARGET", "S_RATE_AXES", "S_RATE_MAX", "S_RATE_V", "S_TI", "VOIGT",
    "T_CUT", "T_KA", "T_NC", "T_P", "T_PMAX", "T_PMIN", "T_RATEMAX", "T_WIDTH",
    "build_periodic_pairs", "cell_propagator", "cell_widths", "periodic_forces",
    "run_periodic_block", "servo_rate", "velocity_gradient",
]
