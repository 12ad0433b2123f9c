"""Euclidean segmentation against a brute-force O(P^2) connected-components reference."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pcmpc.perception import segment


def _brute_labels(pts, gap):
    """Components of "closer than gap" by breadth-first search on the full distance matrix,
    labelled in order of each component's first point."""
    n = pts.shape[0]
    adj = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1]) < gap
    labels = np.full(n, -1)
    c = 0
    for i in range(n):
        if labels[i] >= 0:
            continue
        frontier = [i]
        labels[i] = c
        while frontier:
            j = frontier.pop()
            for k in np.flatnonzero(adj[j] & (labels < 0)):
                labels[k] = c
                frontier.append(k)
        c += 1
    return labels


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 600), gap=st.floats(0.01, 1.0))
def test_segmentation_matches_brute_force_components(seed, n, gap):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-5, 5, (int(rng.integers(1, 8)), 2))
    pts = centres[rng.integers(0, len(centres), n)] + rng.normal(0, rng.uniform(0.01, 0.6), (n, 2))
    rng.shuffle(pts)  # unordered: no scan order to lean on
    cl = segment(pts, gap)
    ref = _brute_labels(pts, gap)
    np.testing.assert_array_equal(cl.labels, ref)
    assert len(cl) == (ref.max() + 1 if n else 0)
    for c in range(len(cl)):
        members = pts[ref == c]
        np.testing.assert_allclose(cl.centroids_m[c], members.mean(axis=0), atol=1e-12)
        assert cl.counts[c] == members.shape[0]
        assert cl.extent_radius_m[c] == pytest.approx(np.hypot(*(members - members.mean(axis=0)).T).max(), abs=1e-12)


def test_exact_gap_is_not_connected_and_input_is_validated():
    cl = segment([[0.0, 0.0], [0.5, 0.0], [0.99, 0.0]], 0.5)
    assert cl.labels.tolist() == [0, 1, 1]  # 0.5 apart: not closer than the gap
    with pytest.raises(ValueError, match="cluster_gap_m"):
        segment([[0.0, 0.0]], 0.0)
    with pytest.raises(ValueError, match="points"):
        segment([[0.0, np.nan]], 0.3)
    assert len(segment(np.zeros((0, 2)), 0.3)) == 0
