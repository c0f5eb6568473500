"""The same seeds give the same networks, bit for bit, for every sampler and geometry.

``tests/data/reference_digests.json`` holds the sha256 digests of the runs listed in
``tests/reference_outputs.py``; a restructuring of the code must leave them unchanged.
A change that is meant to change a sampler's output regenerates the file (and says
so in its commit)::

    python tests/reference_outputs.py > tests/data/reference_digests.json
"""

import json
import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import reference_outputs  # noqa: E402

REFERENCE = json.loads((pathlib.Path(__file__).parent / "data" / "reference_digests.json").read_text())


def test_every_case_has_a_reference():
    assert set(REFERENCE) == set(reference_outputs.CASES)


@pytest.mark.parametrize("name", sorted(reference_outputs.CASES))
def test_same_networks_bit_for_bit(name):
    assert reference_outputs.digest(reference_outputs.run_case(name)) == REFERENCE[name]
