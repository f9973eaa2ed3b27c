"""The mutation fuzzer's fast subset (tests/fuzz, issue 15): every example task, the recipe and
its scene mutated, a real log damaged; each held to the contract of tests/fuzz/engine.py.
The full set: `python -m tests.fuzz --all`."""

from __future__ import annotations

import pytest

from tests.fuzz import FAST, SEED, run


@pytest.fixture(scope="module")
def tally(tmp_path_factory):
    return run(FAST, SEED, work=tmp_path_factory.mktemp("fuzz"))


def test_the_fast_subset_is_at_least_300_mutants(tally):
    assert len(tally.of("file")) >= 300 and len(tally.of("log")) == FAST.logs


def test_every_mutant_meets_the_contract(tally):
    print("\n" + tally.table())
    bad = [f"{o.verdict}: {o.label[:160]}\n    {o.problem}\n    {o.output[:400]}" for o in tally.bad()]
    assert not bad, "\n".join(bad)


def test_both_sides_of_the_contract_are_exercised(tally):
    """The mutants are not all rejected (nor all accepted): the fuzzer sees valid plans too."""
    assert tally.count("file", "valid") >= 10 and tally.count("file", "clean") >= 200


def test_repair_keeps_every_message_of_every_untouched_chunk(tally):
    for o in tally.of("log"):
        assert o.recovered is not None and o.recovered + (o.orphans or 0) >= o.ideal, o.label
