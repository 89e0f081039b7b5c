"""APF (eqs. 3 and 4): forces are the negative gradients of the potentials, point the right way,
vanish beyond rho0, and bend the growth direction."""
from __future__ import annotations

import numpy as np
import pytest

from global_planner import apf


def _num_grad(f, q, h=1e-6):
    q = np.asarray(q, dtype=float)
    return np.array([(f(q + h * e) - f(q - h * e)) / (2 * h) for e in np.eye(2)])


@pytest.mark.parametrize("q,goal,zeta", [((0, 0), (3, 4), 1.0), ((2, -1), (2, 5), 0.3), ((5, 5), (5.1, 5.0), 10.0)])
def test_attractive_force_is_minus_gradient_towards_goal(q, goal, zeta):
    f = apf.attractive_force(q, goal, zeta)
    assert np.allclose(f, -_num_grad(lambda p: apf.attractive_potential(p, goal, zeta), q), atol=1e-5)
    d = np.subtract(goal, q)
    assert np.linalg.norm(f) == pytest.approx(zeta * np.linalg.norm(d))
    assert f @ d > 0 and abs(f[0] * d[1] - f[1] * d[0]) < 1e-9        # parallel, towards the goal


@pytest.mark.parametrize("q,obs", [((1.0, 0.0), [(0.0, 0.0)]), ((0.3, 0.4), [(0.0, 0.0)]),
                                    ((0.5, 0.5), [(0.0, 0.0), (1.2, 0.5)])])
def test_repulsive_force_is_minus_gradient_away_from_obstacles(q, obs):
    eta, rho0 = 2.0, 1.5
    f = apf.repulsive_force(q, obs, eta, rho0)
    g = -_num_grad(lambda p: apf.repulsive_potential(p, obs, eta, rho0), q)
    assert np.allclose(f, g, rtol=1e-4, atol=1e-6)
    if len(obs) == 1:
        away = np.subtract(q, obs[0])
        assert f @ away > 0 and abs(f[0] * away[1] - f[1] * away[0]) < 1e-9


def test_repulsion_vanishes_beyond_rho0_and_grows_closer():
    obs = [(0.0, 0.0)]
    assert np.array_equal(apf.repulsive_force((1.5, 0.0), obs, 1.0, 1.5), np.zeros(2))
    assert np.array_equal(apf.repulsive_force((3.0, 0.0), obs, 1.0, 1.5), np.zeros(2))
    mags = [np.linalg.norm(apf.repulsive_force((r, 0.0), obs, 1.0, 1.5)) for r in (1.4, 1.0, 0.6, 0.2)]
    assert all(a < b for a, b in zip(mags, mags[1:]))
    assert np.isfinite(apf.repulsive_force((0.0, 0.0), obs, 1.0, 1.5)).all()   # on the obstacle: finite


def test_steer_direction_blends_sample_goal_and_obstacle():
    kw = dict(zeta=1.0, eta=1.0, rho0=1.5, weight=1.0, attract_floor=0.5)
    q = np.zeros(2)
    # sample and goal in the same direction, no obstacle: straight there
    d = apf.steer_direction(q, (0.0, 5.0), (0.0, 10.0), np.zeros((0, 2)), **kw)
    assert np.allclose(d, (0.0, 1.0))
    # sample to the east, goal to the north: between the two (equal weights -> 45 deg)
    d = apf.steer_direction(q, (5.0, 0.0), (0.0, 10.0), np.zeros((0, 2)), **kw)
    assert np.allclose(d, np.array([1.0, 1.0]) / np.sqrt(2))
    # an obstacle point just west pushes the direction east
    d_obs = apf.steer_direction(q, (0.0, 5.0), (0.0, 10.0), np.array([[-0.5, 0.0]]), **kw)
    assert d_obs[0] > 0.05 and d_obs[1] > 0 and np.linalg.norm(d_obs) == pytest.approx(1.0)
    # weight 0: the pure random direction
    d0 = apf.steer_direction(q, (5.0, 0.0), (0.0, 10.0), np.array([[-0.5, 0.0]]), **{**kw, "weight": 0.0})
    assert np.allclose(d0, (1.0, 0.0))
