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

"""``infopath thesis``: the thesis value table, the verdicts and a short chapter run."""

import math
import os
import re

from infopath_ros.cli import thesis
from infopath_ros.cli.main import main
import pytest


def test_table_parses_and_every_row_is_cited():
    rows = thesis.load_table()
    assert len(rows) == len(thesis.THESIS_TABLE)
    assert {r.chapter for r in rows} == set(thesis.CHAPTERS)
    for r in rows:
        assert re.fullmatch(r'(figs?\. \d-\d+.*|§\d\.\d\.\d|ch\. \d Results)', r.figure), r.key
        assert r.section and r.page > 0 and r.quote.strip(), r.key
        assert f'p. {r.page}' in r.citation
        if r.kind == 'none':
            assert r.reason, r.key


@pytest.mark.skipif(not os.path.exists(thesis.REFERENCE_TEXT),
                    reason='the thesis OCR text is not on this machine')
def test_every_quote_is_in_the_ocr_text_on_the_cited_page():
    with open(thesis.REFERENCE_TEXT, encoding='utf-8') as f:
        ocr = thesis.ocr_pages(f.read())
    for r in thesis.load_table():
        assert thesis.cited_page(r.quote, ocr) == r.page, (r.key, r.quote)
    # The iteration counts the runs use are the thesis's, on the pages cited.
    for r in thesis.RUNS:
        if r.count_quote:
            assert str(r.shaping_steps) in r.count_quote, r.name
            assert thesis.cited_page(r.count_quote, ocr) == r.count_page, r.name
            assert f'p. {r.count_page}' in r.shaping_cite, r.name
    # A quote that is not in the text has no page.
    assert thesis.cited_page('informative paths on the moon', ocr) is None


def test_ch7_shapes_for_the_thesis_count_which_is_the_config_default():
    ch7 = next(r for r in thesis.RUNS if r.name == 'ch7_hardware')
    over = thesis._overrides(ch7, quick=False)
    assert over['phases.shaping_steps'] == 1130
    assert over['figures.shaping_snapshots'] == [1, 10, 30, 120, 210, 1130]
    # The config (and so `infopath sim`) has the thesis's count and snapshots too.
    cfg = thesis.load_scenario(thesis.config_path(ch7.config))
    assert cfg.shaping_steps == 1130
    assert list(cfg.shaping_snapshots) == over['figures.shaping_snapshots']
    quick = thesis._overrides(ch7, quick=True)
    assert quick['phases.shaping_steps'] == thesis.QUICK_SHAPING_STEPS
    assert max(quick['figures.shaping_snapshots']) <= thesis.QUICK_SHAPING_STEPS


def test_a_bad_row_is_refused_naming_the_field():
    good = dict(thesis.THESIS_TABLE[0])
    for field, value, words in (('quote', '', "missing 'quote'"),
                                ('measure', 'nonsense', "measure 'nonsense'"),
                                ('kind', 'roughly', "kind 'roughly'"),
                                ('runs', 'ch9_none', "runs ['ch9_none']"),
                                ('thesis', 'many', "thesis 'many'")):
        bad = dict(good, **{field: value})
        with pytest.raises(ValueError, match=re.escape(words)):
            thesis.load_table((bad,))
    with pytest.raises(ValueError, match='needs a reason'):
        thesis.load_table((dict(good, kind='none', reason=''),))


def test_verdicts_on_synthetic_values():
    v = thesis.verdict
    assert v('value', 100, 104, 0.05)[0] == 'matches'
    verdict, detail = v('value', 100, 110, 0.05)
    assert verdict == 'differs' and '+10' in detail and '+10.0%' in detail
    assert v('range', (10, 20), 15.0, 0.0)[0] == 'matches'
    assert v('range', (10, 20), (12.0, 19.0), 0.0)[0] == 'matches'
    verdict, detail = v('range', (10, 20), (2.0, 19.0), 0.0)
    assert verdict == 'differs' and '8 below' in detail
    assert v('range', (10, 20), 20.1, 0.01)[0] == 'matches'
    assert v('at_most', 0.0, 1e-12, 1e-9)[0] == 'matches'
    verdict, detail = v('at_most', 0.05, 0.3)
    assert verdict == 'differs' and '+0.25' in detail
    assert v('at_least', 0.0, -0.5)[0] == 'differs'
    assert v('at_least', 0.0, 0.5)[0] == 'matches'
    assert v('equals', 'all_time', 'all_time')[0] == 'matches'
    assert v('equals', 'all_time', 'min_time') == ('differs', 'min_time instead')
    assert v('none', None, None, reason='no coordinates') == ('not comparable',
                                                              'no coordinates')
    assert v('value', 165, math.nan)[0] == 'not comparable'
    with pytest.raises(ValueError, match='kind'):
        v('about', 1, 1)


def test_selecting_a_figure_runs_only_what_it_needs():
    runs, rows = thesis.select(['fig. 2-2'])
    assert [r.name for r in runs] == ['ch2_single_ipc']
    assert rows and all('2-2' in r.figure for r in rows)
    runs, rows = thesis.select(['ch4'])
    assert len(runs) == 5 and {r.chapter for r in rows} == {'ch4'}
    with pytest.raises(ValueError, match='chapter'):
        thesis.select(['chapter two'])


def test_a_quick_chapter_run_writes_a_row_per_table_entry(tmp_path):
    out = str(tmp_path / 'th')
    # A --docs file's sections after the mark survive the rewrite; the rest is replaced.
    (tmp_path / 'thesis.md').write_text(f'stale table\n{thesis.KEPT_MARK}\n## Kept\nkept\n')
    assert main(['thesis', 'ch2', '--quick', '--quiet', '--out', out,
                 '--docs', str(tmp_path / 'thesis.md')]) == 0
    text = (tmp_path / 'th' / 'comparison.md').read_text()
    rows = [r for r in thesis.load_table() if r.chapter == 'ch2']
    verdicts = re.compile(r'\| \*\*(matches|differs|not comparable)\*\*')
    table = [ln for ln in text.splitlines() if verdicts.search(ln)]
    assert len(table) == len(rows)
    for r, line in zip(rows, table):
        assert line.startswith(f'| {r.citation} |')
    # The learning lap is the thesis's 165 whatever the shaping length.
    assert re.search(r'\| 165<br>.*\*\*matches\*\*', table[0])
    links = re.findall(r'\]\(([^)]+\.png)\)', text)
    assert links and all(os.path.exists(os.path.join(out, f)) for f in links)
    assert 'commit' in text and '--quick' in text
    doc = (tmp_path / 'thesis.md').read_text()
    assert '](' not in doc.split('## Running it')[0]   # figures named, not linked
    assert 'stale table' not in doc and doc.count(thesis.KEPT_MARK) == 1
    assert doc.index('## Running it') < doc.index(thesis.KEPT_MARK)
    assert doc.endswith(f'{thesis.KEPT_MARK}\n## Kept\nkept\n')
    assert main(['thesis', 'ch9', '--out', out]) == 2


def test_no_row_of_docs_thesis_differs_without_its_computation_beside_it():
    """Every "differs" of docs/thesis.md names a kept section, written from a bench script."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, 'docs', 'thesis.md'), encoding='utf-8') as f:
        doc = f.read()
    kept = doc[doc.index(thesis.KEPT_MARK):]
    sections = {line[3:].strip() for line in kept.splitlines() if line.startswith('## ')}
    assert set(thesis.EXPLAINED_BY.values()) <= sections
    differs = [line for line in doc[:doc.index(thesis.KEPT_MARK)].splitlines()
               if '**differs**' in line]
    assert differs
    for line in differs:
        named = re.search(r'computed in "([^"]+)" below', line)
        assert named and named.group(1) in sections, line[:160]
