"""The mutation check's list stays applicable: every mutant's text is still in its file, once.

The check itself (``python tests/mutate.py``, an hour or more) runs on demand; this keeps a
refactoring from silently turning its mutants into no-ops.
"""

from pathlib import Path

import pytest

from mutants import EQUIVALENT, MUTANTS

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("mutant", MUTANTS + EQUIVALENT, ids=lambda m: m.name)
def test_mutant_applies_once(mutant):
    assert (REPO / mutant.file).read_text().count(mutant.old) == 1
    assert mutant.new != mutant.old
    for test in mutant.tests:
        if test.startswith("tests/"):
            assert (REPO / test.split("::")[0]).is_file(), test


def test_mutants_are_named_once_and_equivalents_proven():
    names = [m.name for m in MUTANTS + EQUIVALENT]
    assert len(names) == len(set(names))
    assert all(m.proof for m in EQUIVALENT) and not any(m.proof for m in MUTANTS)
