"""The same seeds give the same networks, bit for bit, for every sampler and geometry.

``tests/data/reference_digests.json`` holds the sha256 digests of the runs listed in
``tests/reference_outputs.py``; a restructuring of the code must leave them unchanged.
A change that is meant to change a sampler's output regenerates the file (and says
so in its commit)::

    python tests/reference_outputs.py > tests/data/reference_digests.json

The file also records the versions of the numerical libraries that made the digests
(other releases change the last bits of some networks).  In another environment the
comparison is skipped, saying what differs; CI installs the recorded versions
(``.ci/constraints.txt``, checked here), so there it always runs.  To guard a
restructuring elsewhere, regenerate the file on the unchanged code first.
"""

import json
import pathlib
import re
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import reference_outputs  # noqa: E402

ROOT = pathlib.Path(__file__).parent
DATA = json.loads((ROOT / "data" / "reference_digests.json").read_text())
REFERENCE = DATA["digests"]


def test_every_case_has_a_reference():
    assert set(REFERENCE) == set(reference_outputs.CASES)


def test_ci_installs_the_reference_environment():
    pins = dict(re.findall(r"^([A-Za-z0-9_.-]+)==(\S+)", (ROOT.parent / ".ci" / "constraints.txt").read_text(), re.M))
    assert {p: pins.get(p) for p in reference_outputs.PACKAGES} == {p: DATA["environment"][p]
                                                                    for p in reference_outputs.PACKAGES}


@pytest.mark.parametrize("name", sorted(reference_outputs.CASES))
def test_same_networks_bit_for_bit(name):
    here = reference_outputs.environment()
    other = {k: (v, here.get(k)) for k, v in DATA["environment"].items() if here.get(k) != v}
    if other:
        pytest.skip("the reference digests were made with other library versions (recorded, here): "
                    + ", ".join(f"{k} {a}, {b}" for k, (a, b) in sorted(other.items())))
    assert reference_outputs.digest(reference_outputs.run_case(name)) == REFERENCE[name]
