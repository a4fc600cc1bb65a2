"""The mutation check's list follows the code (:mod:`tests.mutate`): every
mutant's text is in its file exactly once, and planting it changes the file,
so a refactor that moves a line shows here, not as a silently stale mutant."""
from __future__ import annotations

import pytest

from tests.mutate import GROUPS, ROOT, _locate

MUTANTS = [pytest.param(m, id=f"{g}: {m.name}") for g, (_args, ms) in GROUPS.items() for m in ms]


@pytest.mark.parametrize("mutant", MUTANTS)
def test_mutant_applies_once(mutant):
    path = _locate(ROOT, mutant)
    assert path is not None, f"{mutant.name}: text not found once in {mutant.files}"
    text = path.read_text()
    assert mutant.apply(text) != text


def test_every_group_names_tests_that_exist():
    for g, (args, mutants) in GROUPS.items():
        files = [a for a in args if a.endswith(".py")]
        assert files and mutants, g
        assert all((ROOT / f).is_file() for f in files), (g, files)
