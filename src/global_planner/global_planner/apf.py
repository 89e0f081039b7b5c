"""Artificial potential field (paper section 3.3), used to bias the growth direction of RRT*.

Attractive potential (eq. 3):  U_att(q) = 1/2 zeta rho(q, q_goal)^2
    F_att = -grad U_att = zeta (q_goal - q)
Repulsive potential (eq. 4):   U_rep(q) = 1/2 eta (1/rho - 1/rho0)^2   for rho = rho(q, q_obs) < rho0, else 0
    F_rep = -grad U_rep = eta (1/rho - 1/rho0) / rho^2 * (q - q_obs) / rho

q_obs is the nearest point of each obstacle (reef polygon or area boundary) to q, so every
obstacle within rho0 pushes once. Units: map ENU [m]; zeta [1/m] and eta [m] make the forces
dimensionless direction weights here (they only steer the tree, nothing is integrated).

The growth direction blends the random direction with the field (``steer_direction``): the field
is scaled by the attraction's magnitude (floored), so ``apf_weight`` = 1 gives the goal the same
pull as the random sample and repulsion keeps its ratio to attraction as eqs. 3 and 4 define it.
"""
from __future__ import annotations

import numpy as np


def attractive_potential(q, goal, zeta: float) -> float:
    d = np.asarray(goal, dtype=float) - np.asarray(q, dtype=float)
    return 0.5 * zeta * float(d @ d)


def attractive_force(q, goal, zeta: float) -> np.ndarray:
    """-grad of eq. 3: points from q to the goal, magnitude zeta * rho."""
    return zeta * (np.asarray(goal, dtype=float) - np.asarray(q, dtype=float))


def repulsive_potential(q, obstacle_points, eta: float, rho0: float) -> float:
    q = np.asarray(q, dtype=float)
    pts = np.asarray(obstacle_points, dtype=float).reshape(-1, 2)
    rho = np.linalg.norm(q - pts, axis=1)
    m = (rho < rho0) & (rho > 0.0)
    return float(0.5 * eta * ((1.0 / rho[m] - 1.0 / rho0) ** 2).sum())


def repulsive_force(q, obstacle_points, eta: float, rho0: float, rho_min: float = 1e-6) -> np.ndarray:
    """-grad of eq. 4, summed over obstacle points closer than rho0; points away from them.

    rho is floored at rho_min so a point on an obstacle gets a large, finite push."""
    q = np.asarray(q, dtype=float)
    pts = np.asarray(obstacle_points, dtype=float).reshape(-1, 2)
    diff = q - pts
    rho = np.sqrt((diff ** 2).sum(axis=1))
    m = rho < rho0
    if not np.any(m):
        return np.zeros(2)
    r = np.maximum(rho[m], rho_min)
    mag = eta * (1.0 / r - 1.0 / rho0) / (r * r)
    unit = diff[m] / r[:, None]
    return (mag[:, None] * unit).sum(axis=0)


def steer_direction(q, sample, goal, obstacle_points, *, zeta: float, eta: float, rho0: float,
                    weight: float, attract_floor: float) -> np.ndarray:
    """Unit growth direction at tree node q towards a random sample, biased by the field.

    d = unit(sample - q) + weight * (F_att + F_rep) / max(|F_att|, zeta * attract_floor)
    Falls back to the pure random direction when the blend vanishes."""
    q = np.asarray(q, dtype=float)
    u = np.asarray(sample, dtype=float) - q
    nu = float(np.hypot(u[0], u[1]))
    u = u / nu if nu > 0.0 else np.zeros(2)
    f_att = attractive_force(q, goal, zeta)
    f = f_att + repulsive_force(q, obstacle_points, eta, rho0)
    scale = max(float(np.hypot(f_att[0], f_att[1])), zeta * attract_floor, 1e-12)
    d = u + weight * f / scale
    nd = float(np.hypot(d[0], d[1]))
    if nd < 1e-9:
        return u
    return d / nd
