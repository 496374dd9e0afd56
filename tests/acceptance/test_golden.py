"""Every run of the hashed set is byte for byte what the release before the redesign computed.

``tests/golden/golden_digests.json`` holds the SHA-256 of each case's record as a2da818 computed
it (``python tests/golden/golden_runs.py`` there); the cases cover fixed and changing graphs, both
estimate stores, faults, the safety filter, digraphs and both plants (``golden_runs.CASES``).
"""
import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "golden"))
import golden_runs  # noqa: E402

EXPECTED = json.loads(golden_runs.DIGESTS.read_text())


def test_every_case_has_a_digest():
    assert sorted(EXPECTED) == sorted(golden_runs.CASES)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(golden_runs.CASES))
def test_run_is_bit_identical_to_the_release_before(name):
    assert golden_runs.digest(golden_runs.run_case(name)) == EXPECTED[name]
