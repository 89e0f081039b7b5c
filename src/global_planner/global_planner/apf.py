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

import math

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


def _repulsion(qx: float, qy: float, obstacle_points, eta: float, rho0: float, rho_min: float) -> tuple[float, float]:
    """The summed repulsive force (eq. 4) at (qx, qy), Python floats (few points: no arrays)."""
    fx = fy = 0.0
    for ox, oy in obstacle_points:
        dx, dy = qx - float(ox), qy - float(oy)
        rho = math.sqrt(dx * dx + dy * dy)
        if rho < rho0:
            r = max(rho, rho_min)
            mag = eta * (1.0 / r - 1.0 / rho0) / (r * r)
            fx += mag * (dx / r)
            fy += mag * (dy / r)
    return fx, fy


def repulsive_force(q, obstacle_points, eta: float, rho0: float, rho_min: float = 1e-6) -> np.ndarray:
    """-grad of eq. 4, summed over obstacle points closer than rho0; points away from them.

    rho is floored at rho_min so a point on an obstacle gets a large, finite push."""
    pts = np.asarray(obstacle_points, dtype=float).reshape(-1, 2)
    return np.array(_repulsion(float(q[0]), float(q[1]), pts.tolist(), eta, rho0, rho_min))


def steer_direction(q, sample, goal, obstacle_points, *, zeta: float, eta: float, rho0: float,
                    weight: float, attract_floor: float) -> np.ndarray:
    """Unit growth direction at tree node q towards a random sample, biased by the field.

    d = unit(sample - q) + weight * (F_att + F_rep) / max(|F_att|, zeta * attract_floor)
    Falls back to the pure random direction when the blend vanishes. Scalar arithmetic: it runs
    once per RRT* iteration."""
    qx, qy = float(q[0]), float(q[1])
    ux, uy = float(sample[0]) - qx, float(sample[1]) - qy
    nu = float(np.hypot(ux, uy))
    ux, uy = (ux / nu, uy / nu) if nu > 0.0 else (0.0, 0.0)
    ax, ay = zeta * (float(goal[0]) - qx), zeta * (float(goal[1]) - qy)
    pts = obstacle_points.tolist() if isinstance(obstacle_points, np.ndarray) else obstacle_points
    rx, ry = _repulsion(qx, qy, pts, eta, rho0, 1e-6)
    fx, fy = ax + rx, ay + ry
    scale = max(float(np.hypot(ax, ay)), zeta * attract_floor, 1e-12)
    dx, dy = ux + weight * fx / scale, uy + weight * fy / scale
    nd = float(np.hypot(dx, dy))
    if nd < 1e-9:
        return np.array([ux, uy])
    return np.array([dx / nd, dy / nd])
