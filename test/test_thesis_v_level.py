# Copyright 2026 The infopath_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
``bench/thesis_v_level.py``: why V's level differs from the thesis (docs/thesis.md).

The conclusion rests on computed properties of ch. 2 with the thesis's stated gains:
the learning lap excites every direction of ``a`` (``Lambda`` full rank), so
``a_tilde`` ends near 0 whatever the integration scheme; with ``w = 30`` no ``gamma``
leaves both the thesis's ``a_tilde`` (``(1/2)|a_tilde|^2 >= 326``) and its integral
parameter error (``<= 40``), nor in ch. 3 with ``w = 1``; and a 7 x 7 sum without area
element scales each cell's moments by ``49 / |V_i|``.
"""

from _fixtures import bench_module
from infopath_ros.core.voronoi import polygon_area
import numpy as np

#: The thesis's ch. 2 V after learning needs (1/2)|a_tilde|^2 >= 7450 - (8000 - 876):
#: fig. 2-3's top tick bounds V0 = H + 7450 and H does not change while learning.
HALF_MIN = 876.0 - (8000.0 - 7450.0)


def test_ch2_learning_lap_excites_every_direction_and_the_estimate_converges():
    """Lambda from the engine equals the plain sum of the recorded data; a~ -> 0 either way."""
    mod = bench_module('thesis_v_level')
    sc = mod.ch2_scenario()
    team, basis, weight, V0 = mod.learning_lap(sc)
    a, g = sc.a_true, sc.gains
    assert len(basis) == 165                              # fig. 2-4c's learning lap
    assert abs(V0 - (0.5 * a @ a + team.cost())) < 1e-9   # V = H + (1/2) a~^T a~, a_hat = 0
    # Independent: (2.18) as one sum over the recorded positions.
    lam_sum = sc.dt * np.einsum('s,sm,sn->mn', weight[:, 0], basis[:, 0], basis[:, 0])
    np.testing.assert_allclose(team.Lam[0], lam_sum, rtol=1e-12, atol=1e-15)
    ev = np.linalg.eigvalsh(lam_sum)
    assert ev[0] > 2e-3                                   # full rank: 0.0031 s
    # A direction holds a~ through 10 s of shaping within the thesis's 0.5 % only if
    # gamma lambda T <= 0.0025; the weakest one decays by exp(-2 gamma lambda_min T).
    assert 2 * g.gamma * ev[0] * sc.shaping_steps * sc.dt > 100
    half_engine = mod.half_norm(team.a_hat[0] - a, g.Gamma)
    assert half_engine < 1e-3 < HALF_MIN
    # The replay is the engine's law (same steps, same numbers) ...
    a_semi, _, err = mod.replay(basis[:, 0], weight[:, 0], a, dt=sc.dt, gamma=g.gamma,
                                Gamma=g.Gamma)
    np.testing.assert_allclose(a_semi, team.a_hat[0], rtol=0, atol=1e-12)
    assert abs(err - team.param_err[0]) < 1e-9 * err
    # ... and two other schemes, the exact exponential of each step and explicit
    # Euler, agree: no scheme leaves the thesis's a~.
    for scheme in ('exact', 'explicit'):
        a_x, _, _ = mod.replay(basis[:, 0], weight[:, 0], a, dt=sc.dt, gamma=g.gamma,
                               Gamma=g.Gamma, scheme=scheme)
        assert mod.half_norm(a_x - a, g.Gamma) < 1e-3


def test_ch2_no_gamma_gives_both_the_thesis_error_and_its_integral():
    """With w = 30, (1/2)|a~|^2 >= 326 forces I > 40 and I <= 40 forces a~ ~ 0 (two schemes)."""
    mod = bench_module('thesis_v_level')
    sc = mod.ch2_scenario()
    _, basis, weight, _ = mod.learning_lap(sc)
    g = sc.gains
    factors = 10.0 ** np.linspace(-3, 4, 15)
    sweep = mod.gamma_sweep(basis[:, 0], weight[:, 0], sc.a_true, dt=sc.dt, gamma=g.gamma,
                            Gamma=g.Gamma, factors=factors)
    for scheme, (err, half) in sweep.items():
        assert np.all(np.diff(err) < 0) and np.all(np.diff(half) <= 1e-9), scheme
        assert np.all(err[half >= HALF_MIN] > 40.0), scheme
        assert np.all(half[err <= 40.0] < 1.0), scheme
        assert (half >= HALF_MIN).any() and (err <= 40.0).any(), scheme   # both reachable
    # The stated gamma is on the converged side.
    assert sweep['semi'][1][np.argmin(abs(factors - 1))] < 1e-3


def test_ch3_no_gamma_gives_both_the_thesis_error_and_its_integral():
    """ch. 3 (full learning laps, w = 1): the thesis's a~ forces I > 2, I <= 2 forces a~ ~ 0."""
    mod = bench_module('thesis_v_level')
    d = mod.ch3_numbers(factors=(0.1, 1.0, 100.0))
    assert d['rank'] == 25 and d['lam_min'] > 0
    half, err = d['half'], d['I']
    assert np.all(np.diff(half) < 0) and np.all(np.diff(err) < 0)
    assert half[0] >= d['target'] and err[0] > 2.0     # small gamma: error left, I too big
    assert err[-1] <= 2.0 and half[-1] < 1e-6            # large gamma: I fits, a~ gone
    assert half[1] < d['target'] and err[1] > 2.0        # the stated gamma: neither


def test_a_7x7_sum_without_area_scales_each_cell_by_49_over_its_area():
    """The scaled moments against the literal 7 x 7 lattice on exact cells (no shared code)."""
    mod = bench_module('thesis_v_level')
    sc = mod.ch2_scenario()
    team = mod.Team(sc)
    part = team.partition
    scaled = mod.ScaledPartition(part)
    area = np.asarray(part.area)
    assert area.min() > 0
    np.testing.assert_allclose(scaled.km, 49.0 / area[:, None] * part.km)
    np.testing.assert_allclose(scaled.kq, 49.0 / area[:, None] * part.kq)
    np.testing.assert_allclose(scaled.kl, 49.0 / area[:, None, None] * part.kl)
    H, sensing, path = mod.cost_parts(team, sc.a_true)
    H_b, sensing_b, path_b = mod.cost_parts(team, sc.a_true, scaled)
    assert path_b == path
    # Independent: exact polygons, the 7 x 7 box lattice, every kept point weighted 1.
    H_lit = mod.literal_cost(team, sc.a_true)
    assert abs(H_lit - H_b) < 0.05 * H_b
    # The same lattice with weight |V_i| / (points kept) is an integral: today's H.
    ref = 0.0
    for i, poly in enumerate(mod.voronoi_polygons(team.waypoints, sc.region)):
        q, wts = mod.cell_points(poly)
        np.testing.assert_allclose(wts.sum(), polygon_area(poly))
        ref += float((wts * ((q - team.waypoints[i]) ** 2).sum(axis=1)
                      * (sc.basis.evaluate(q) @ sc.a_true)).sum())
    assert abs(0.5 * sc.gains.W_s * ref - sensing) < 0.02 * sensing
    # The scale is the cells' count over their size: ~49 n / |Q| on a near-even partition.
    assert 0.5 * 49 * len(area) < sensing_b / sensing < 2 * 49 * len(area)
