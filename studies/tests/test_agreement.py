"""studies/agreement.py: the kinematic and pymunk backends agree on the time to the goal."""

from __future__ import annotations

import pytest

pytest.importorskip("pymunk")


@pytest.mark.expensive
def test_agreement_over_eight_seeds():
    from studies.agreement import compare

    for body in ("circle", "square"):
        rows = compare(body, 6, 0.3, range(8))
        assert all(abs(r["rel_diff"]) <= 0.15 for r in rows), rows
