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
``bench/thesis_consensus.py``: why ch. 5's consensus differs from the thesis (docs/thesis.md).

The conclusion rests on three computed properties: the script's own integration of the
team's law (4.11)-(4.17) is the engine's (so its readings are readings of our model);
the consensus pull alone contracts a disagreement by a closed-form factor per step
(semi-implicit, explicit, exact); and in ch. 5, where each robot's ``Lambda_r`` excites
only part of the 25 directions, the consensus error left at the end of a 100-step lap
is set by how far the data have converged the estimates, not by the consensus gain: no
reading of the stated gains converges it, a larger consensus gain does not help, and a
larger data weight does.
"""

import os

from _fixtures import bench_module
from infopath_ros.core.scenario import load_scenario
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _scenario(name):
    return load_scenario(os.path.join(ROOT, 'config', f'{name}.yaml'))


def test_replay_is_the_engines_team_law_on_ch4():
    """The script's robot-by-robot step gives the engine's consensus error and estimates."""
    mod = bench_module('thesis_consensus')
    sc = _scenario('ch4_multi_ipc')
    rec = mod.record(sc)
    g = sc.gains
    assert len(rec['basis']) == 134 and (rec['lap_steps'] > 0).all()
    trace, a_end, _ = mod.replay(rec['basis'], rec['weight'], sc.a_true, dt=sc.dt,
                                 gamma=g.gamma, zeta=g.zeta, l_weight=g.l_const)
    eng = rec['consensus']
    np.testing.assert_allclose(trace, eng, rtol=0, atol=1e-9 * eng.max())
    np.testing.assert_allclose(a_end, rec['a_hat'], rtol=0, atol=1e-9)
    # Independent: (4.11) as one sum over the recorded data; every ch. 4 robot flies
    # the whole square, so each Lambda_r has full rank.
    ranks, team_rank, Lam = mod.excitation(rec['basis'], rec['weight'], sc.dt)
    k, w = rec['basis'][:, 3], rec['weight'][:, 3]
    np.testing.assert_allclose(Lam[3], sc.dt * (w[:, None] * k).T @ k, rtol=1e-12)
    assert ranks == [25] * 10 and team_rank == 25


def test_the_pull_contracts_a_disagreement_by_the_closed_form_factor():
    """No data: one step multiplies a_r - mean by the factor of each scheme, keeps the mean."""
    mod = bench_module('thesis_consensus')
    rng = np.random.default_rng(3)
    n, m, dt = 10, 25, 0.01
    a0 = 50.0 + rng.uniform(0.0, 10.0, (n, m))
    mean = a0.mean(axis=0)
    zero_b, zero_w = np.zeros((1, n, m)), np.zeros((1, n))
    for zl in (10.0, 2.0, 100.0):
        for scheme in ('semi', 'explicit', 'exact'):
            fac = mod.disagreement_factor(scheme, zl=zl, n=n, dt=dt)
            if fac < 0:
                continue                              # explicit and unstable: no projection
            _, a1, _ = mod.replay(zero_b, zero_w, np.zeros(m), dt=dt, gamma=2000.0,
                                  zeta=zl, l_weight=1.0, scheme=scheme, a0=a0)
            np.testing.assert_allclose(a1.mean(axis=0), mean, rtol=1e-12)
            np.testing.assert_allclose(a1 - mean, fac * (a0 - mean), atol=1e-9)
    # zeta l = 10 with N = 10 and dt = 0.01: forward Euler averages exactly; the engine's
    # step leaves 47 % of the disagreement, the exact flow exp(-1).
    assert mod.disagreement_factor('explicit', zl=10.0, n=n, dt=dt) == 0.0
    assert abs(mod.disagreement_factor('semi', zl=10.0, n=n, dt=dt) - 0.9 / 1.9) < 1e-15
    assert abs(mod.disagreement_factor('exact', zl=10.0, n=n, dt=dt) - np.exp(-1.0)) < 1e-15


def test_ch5_consensus_left_after_a_100_step_lap_follows_the_data_not_the_gain():
    """ch. 5 (constant-speed lap of 100 steps): no stated reading converges; w does, zeta not."""
    mod = bench_module('thesis_consensus')
    sc = _scenario('ch5_multi_pic')
    g = sc.gains
    rec = mod.record_constant_speed(sc, 100)
    basis, weight = rec['basis'], rec['weight']
    assert len(basis) == 100
    ranks, team_rank, _ = mod.excitation(basis, weight, sc.dt)
    assert max(ranks) < 25 and team_rank == 25     # consensus has to carry the rest

    def ratio(**kw):
        args = {'dt': sc.dt, 'gamma': g.gamma, 'zeta': g.zeta, 'l_weight': g.l_const}
        w_scale = kw.pop('w_scale', 1.0)
        args.update(kw)
        trace = mod.replay(basis, weight * w_scale, sc.a_true, **args)[0]
        return mod.r_of(trace, len(basis))

    today = ratio()
    stated = [today, ratio(scheme='explicit'), ratio(scheme='exact'),
              ratio(zeta=g.zeta / 10, l_weight=10 * g.l_const), ratio(scheme='euler')]
    assert min(stated) > 10 * mod.CONVERGED           # none converged at the end of learning
    assert abs(stated[3] - today) < 1e-12               # zeta l is all the law sees
    assert ratio(zeta=10 * g.zeta) > today             # a stronger pull does not help
    more = [ratio(w_scale=f) for f in (1.0, 3.0, 10.0)]
    assert more[0] > more[1] > more[2] and more[2] < today / 3   # more data does
