"""Tests of formation_control.graph (paper section 4.1)."""

import numpy as np
import pytest

from agv_common.errors import ParameterError
from formation_control.graph import CommGraph, GraphError, bidirectional


def test_laplacian_of_directed_triangle_by_hand():
    # F1 listens to L and F2; F2 listens to L
    g = CommGraph(("L", "F1", "F2"), (("F1", "L"), ("F1", "F2"), ("F2", "L")), "L")
    np.testing.assert_array_equal(g.adjacency, [[0, 0, 0], [1, 0, 1], [1, 0, 0]])
    np.testing.assert_array_equal(g.in_degree, [0, 2, 1])
    np.testing.assert_array_equal(g.out_degree, [2, 0, 1])
    np.testing.assert_array_equal(g.degree_matrix, np.diag([0, 2, 1]))
    np.testing.assert_array_equal(g.laplacian, [[0, 0, 0], [-1, 2, -1], [-1, 0, 1]])
    np.testing.assert_allclose(g.eigenvalues, [0, 1, 2], atol=1e-12)
    np.testing.assert_array_equal(g.grounded_laplacian, [[2, -1], [0, 1]])
    np.testing.assert_allclose(g.grounded_eigenvalues, [1, 2], atol=1e-12)
    assert g.neighbours("F1") == ("L", "F2")
    assert g.neighbours("L") == ()
    np.testing.assert_array_equal(g.hops, [0, 1, 1])
    np.testing.assert_array_equal(g.heading_weights("F1"), [1.0, 0.0])


def test_undirected_ring_spectrum():
    names = tuple(f"r{k}" for k in range(4))
    g = CommGraph(names, bidirectional(zip(names, names[1:] + names[:1], strict=True)), "r0")
    expected = 2 * np.eye(4) - np.roll(np.eye(4), 1, axis=1) - np.roll(np.eye(4), -1, axis=1)
    np.testing.assert_array_equal(g.laplacian, expected)
    np.testing.assert_allclose(g.eigenvalues, [0, 2, 2, 4], atol=1e-12)
    # leaderless: max |1 - eps*lambda| over non-zero eigenvalues
    assert g.predicted_contraction(0.2, grounded=False) == pytest.approx(max(0.6, 0.2))
    # grounded: follower block is the path r1-r2-r3 tied to r0 at both ends
    np.testing.assert_allclose(g.grounded_eigenvalues, [2 - np.sqrt(2), 2, 2 + np.sqrt(2)])


def test_directed_ring_has_complex_eigenvalues():
    names = ("a", "b", "c")
    g = CommGraph(names, (("b", "a"), ("c", "b"), ("a", "c")), "a")
    ev = g.eigenvalues
    assert np.iscomplexobj(ev)
    np.testing.assert_allclose(np.sort_complex(ev), np.sort_complex(1 - np.exp(
        2j * np.pi * np.arange(3) / 3)), atol=1e-12)


def test_spanning_tree_names_cut_off_robots():
    names = ("L", "A", "B", "C")
    with pytest.raises(GraphError, match=r"cut off.*B, C"):
        CommGraph(names, (("A", "L"), ("B", "C"), ("C", "B")), "L")
    # B -> C chain from A fixes it
    g = CommGraph(names, (("A", "L"), ("B", "A"), ("C", "B")), "L")
    np.testing.assert_array_equal(g.hops, [0, 1, 2, 3])
    # the leader may receive from others; edges point the right way
    with pytest.raises(GraphError, match="cut off.*A"):
        CommGraph(("L", "A"), (("L", "A"),), "L")


@pytest.mark.parametrize(("edges", "match"), [
    ((("A", "L"), ("A", "L")), "duplicate edge"),
    ((("A", "A"), ("A", "L")), "self-loop"),
    ((("A", "L"), ("Z", "L")), "unknown robot 'Z'"),
    ((), "no edges"),
])
def test_bad_edges_rejected(edges, match):
    with pytest.raises(GraphError, match=match):
        CommGraph(("L", "A"), edges, "L")


def test_bad_names_rejected():
    with pytest.raises(GraphError, match="empty graph"):
        CommGraph((), (), "L")
    with pytest.raises(GraphError, match="leader 'X'"):
        CommGraph(("L", "A"), (("A", "L"),), "X")
    with pytest.raises(GraphError, match="duplicate robot names"):
        CommGraph(("L", "A", "A"), (("A", "L"),), "L")
    g = CommGraph(("L", "A"), (("A", "L"),), "L")
    with pytest.raises(GraphError, match="unknown robot 'Q'"):
        g.neighbours("Q")
    assert issubclass(GraphError, ParameterError) and issubclass(GraphError, ValueError)


def test_gain_check():
    names = tuple(f"r{k}" for k in range(6))
    g = CommGraph(names, bidirectional(zip(names, names[1:] + names[:1], strict=True)), "r0")
    rho = g.check_gain(0.3)
    assert rho == pytest.approx(g.predicted_contraction(0.3)) and rho < 1
    with pytest.raises(GraphError, match=r"0.5 \* 2 = 1 >= 1"):
        g.check_gain(0.5)
    with pytest.raises(GraphError, match="epsilon must be"):
        g.check_gain(-0.1)
    # in-degree bound passes for a single-listener chain with eps 0.9, contraction 0.1
    chain = CommGraph(("a", "b"), (("b", "a"),), "a")
    assert chain.check_gain(0.9) == pytest.approx(0.1)
    with pytest.raises(GraphError, match="unstable gain"):
        chain.check_gain(1.5)


def test_contraction_matches_simulation_of_grounded_error():
    names = tuple(f"r{k}" for k in range(6))
    g = CommGraph(names, bidirectional(zip(names, names[1:] + names[:1], strict=True)), "r0")
    eps = 0.3
    m = np.eye(5) - eps * g.grounded_laplacian
    e = np.random.default_rng(3).normal(size=5)
    norms = []
    for _ in range(200):
        e = m @ e
        norms.append(np.linalg.norm(e))
    measured = (norms[-1] / norms[99]) ** (1 / 100)
    np.testing.assert_allclose(measured, g.predicted_contraction(eps), rtol=1e-3)
