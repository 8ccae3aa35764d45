"""The README stays true: its contract table is the contract, and its commands exist."""
import re
from pathlib import Path

from hev_msgs_py.topics import contract_table_markdown

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()


def test_contract_table_is_current():
    assert contract_table_markdown() in README, 'README contract table differs from hev-contract; regenerate it'


def test_two_setup_commands_and_ci_use_them():
    assert 'make demo' in README and 'make test' in README
    ci = (ROOT / '.ci' / 'run').read_text()
    assert re.search(r'^make test\b', ci, re.M)
    mk = (ROOT / 'Makefile').read_text()
    assert re.search(r'^demo: .*\n\t\$\(VENV\)/bin/hev-run', mk, re.M)
    assert re.search(r'^test: .*\n\t\$\(PY\) -m pytest', mk, re.M)


def test_no_unfilled_placeholders():
    for word in ('RECORD_REPLAY', 'SWEEP_RESULTS', 'RECOGNISER', 'PERFORMANCE', 'CHOICES', 'LIMITATIONS', 'TODO'):
        assert re.search(rf'^{word}$', README, re.M) is None, word


def test_test_tiers_are_documented_and_make_test_runs_everything():
    fast = '.venv/bin/python -m pytest -m "not slow and not graph and not process"'
    assert fast in README and fast in (ROOT / 'pytest.ini').read_text()
    assert re.search(r'^test: .*\n\t\$\(PY\) -m pytest \$\(ARGS\)$', (ROOT / 'Makefile').read_text(), re.M)
    ini = (ROOT / 'pytest.ini').read_text()
    for marker in ('slow', 'graph', 'process'):
        assert re.search(rf'^    {marker}: ', ini, re.M), marker
