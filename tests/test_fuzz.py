"""The fuzz harness (tests/fuzz_harness.py) in every ``make test``: the crashing inputs it
found, kept in tests/fuzz_corpus/<target>/, replayed as regression cases, and a short seeded
run of every target (``make fuzz`` runs 10,000 inputs per target).

A regression input fails this test if its target raises anything but the documented one-line
error, hangs (5 s of CPU) or runs out of memory; the seeded run likewise for any of its
inputs (it counts its inputs, so a harness that silently ran nothing fails too).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fuzz_harness import CORPUS, TARGETS, check_one, fuzz

#: Inputs per target in the seeded run: seconds per target (make fuzz: 10,000).
QUICK_EXAMPLES = 25


def _corpus() -> list[tuple[str, Path]]:
    return [(t, f) for t in sorted(TARGETS) for f in sorted((CORPUS / t).glob("*"))
            if f.is_file()]


@pytest.mark.parametrize(("target", "path"), _corpus(),
                         ids=[f"{t}/{f.name}" for t, f in _corpus()])
def test_fuzz_regression_input(target: str, path: Path, tmp_path: Path) -> None:
    t = TARGETS[target]
    for s in t.seeds()[:1]:  # imports and caches first: their time is not the input's
        check_one(t, s, tmp_path)
    assert check_one(t, path.read_bytes(), tmp_path) is None


def test_corpus_has_regression_inputs() -> None:
    """The crashes the harness found are kept (one file at least per target that had one)."""
    assert _corpus(), "tests/fuzz_corpus is empty"


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_fuzz_seeded_run(target: str) -> None:
    r = fuzz(TARGETS[target], QUICK_EXAMPLES, seed=19, corpus=None, quiet=True)
    assert r.inputs == QUICK_EXAMPLES
    assert r.crashes == [], r.crashes
