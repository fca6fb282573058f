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

"""Tests of ``infopath sim``: the files it writes and what they contain."""

import csv
import json
import os

from infopath_ros.cli.main import main
import pytest

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config')
COLUMNS = ['step', 't', 'phase', 'V', 'H', 'mean_waypoint_error_true', 'mean_waypoint_error_est',
           'param_error_integral', 'consensus_error']


@pytest.fixture(scope='module')
def ch4_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('ch4')
    rc = main(['sim', os.path.join(CONFIG, 'ch4_6_1_wn_case1.yaml'), '--out', str(out),
               '--steps', '60', '--resolution', '64', '--quiet'])
    assert rc == 0
    return out


def test_metrics_csv_has_a_row_per_step_with_the_contract_columns(ch4_run):
    with open(ch4_run / 'metrics.csv') as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert reader.fieldnames[:len(COLUMNS)] == COLUMNS
    summary = json.loads((ch4_run / 'summary.json').read_text())
    assert len(rows) == 1 + summary['learning_steps'] + summary['shaping_steps']
    assert [int(r['step']) for r in rows] == list(range(len(rows)))
    assert {r['phase'] for r in rows} == {'learning', 'shaping'}
    assert rows[-1]['phase'] == 'shaping' and summary['shaping_steps'] == 60
    assert float(rows[-1]['t']) == pytest.approx(0.01 * (len(rows) - 1))


def test_summary_json_contract(ch4_run):
    s = json.loads((ch4_run / 'summary.json').read_text())
    assert s['scenario']['name'] == 'ch4_6_1_wn_case1'
    assert s['scenario']['phases']['shaping_steps'] == 60
    assert len(s['a_true']) == 25 and s['a_true'][0] == 80.0
    assert len(s['basis']['centres']) == 25 and s['basis']['centres'][0] == [0.1, 0.1]
    assert s['basis']['sigma'] == 0.4 and s['basis']['rho_trunc'] == 0.2
    assert len(s['robots']) == 2
    for r in s['robots']:
        assert len(r['initial_path']) == len(r['final_path']) == 40
        assert all(len(p) == 2 for p in r['final_path'])
        assert len(r['a_hat']) == 25
        assert r['initial_path'] != r['final_path']
    assert set(COLUMNS) - {'phase'} <= set(s['final_metrics'])
    assert s['wall_time_s'] > 0
    for name in s['figures']:
        assert (ch4_run / name).stat().st_size > 10_000


def test_figures_are_written(ch4_run):
    for name in ('paths_learning.png', 'paths_shaping.png', 'lyapunov.png', 'errors.png',
                 'field_estimate.png', 'field_learning.png', 'coefficients.png'):
        assert (ch4_run / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_bad_scenario_exits_1_with_a_message_naming_the_key(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    text = open(os.path.join(CONFIG, 'ch2_single_ipc.yaml')).read()
    bad.write_text(text.replace('K: 50', 'K: -5'))
    assert main(['sim', str(bad), '--out', str(tmp_path / 'o'), '--quiet']) == 1
    err = capsys.readouterr().err
    assert 'controller.K' in err and '-5' in err
    assert not (tmp_path / 'o').exists()       # validated before anything ran


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(['sim'])
    assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        main(['--help'])
    assert info.value.code == 0
    assert 'sim' in capsys.readouterr().out


@pytest.mark.parametrize('value, why', [('0', 'must be >= 1, got 0'),
                                        ('-3', 'must be >= 1, got -3'),
                                        ('two', "must be an integer >= 1, got 'two'")])
def test_lp_threads_below_one_is_a_usage_error_naming_the_option(tmp_path, capsys, value, why):
    """``--lp-threads``: argparse refuses it (exit 2) before the scenario is read or run."""
    with pytest.raises(SystemExit) as info:
        main(['sim', os.path.join(CONFIG, 'ch2_single_ipc.yaml'), '--out',
              str(tmp_path / 'o'), '--quiet', '--lp-threads', value])
    assert info.value.code == 2
    assert f'argument --lp-threads: {why}' in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()
