"""The gmsh attenuator barrier: groups, shared nodes, the top-rope path, bad geometry."""
import numpy as np
import pytest

from meshes.barrier import BarrierGeometry, build_barrier
from meshes.gmsh_io import ordered_path, read_msh


@pytest.fixture(scope="module")
def barrier(tmp_path_factory):
    g = BarrierGeometry(mesh_size=1.0)
    path = build_barrier(g, str(tmp_path_factory.mktemp("b") / "barrier.msh"))
    return g, read_msh(path)


def test_groups_and_shared_nodes(barrier):
    g, (X, groups) = barrier
    for name in ("net", "posts", "top_rope", "retention_ropes", "lateral_ropes", "net_bottom",
                 "post_feet", "post_heads", "anchors", "slope"):
        assert name in groups
    heads = groups["post_heads"][1]
    net_nodes = np.unique(groups["net"][1])
    assert np.isin(heads, net_nodes).all()                       # the net hangs from the post heads
    assert np.isin(heads, np.unique(groups["posts"][1])).all()   # posts end at the heads
    assert len(groups["retention_ropes"][1]) == 2 * g.n_posts and len(groups["lateral_ropes"][1]) == 2
    assert len(groups["posts"][1]) == g.n_posts                  # one truss element per post
    # post lengths and spacing as given
    feet = X[groups["post_feet"][1]]
    assert np.allclose(np.linalg.norm(X[heads] - feet, axis=1), g.post_height)
    assert np.allclose(np.diff(np.sort(X[heads, 0])), g.post_spacing)
    # net: width between outer posts, hanging length, area
    tri = groups["net"][1]
    area = 0.5 * np.linalg.norm(np.cross(X[tri[:, 1]] - X[tri[:, 0]], X[tri[:, 2]] - X[tri[:, 0]]), axis=1).sum()
    assert area == pytest.approx((g.n_posts - 1) * g.post_spacing * g.net_hanging_length, rel=1e-12)


def test_top_rope_path_runs_over_the_net_top_edge(barrier):
    g, (X, groups) = barrier
    path = ordered_path(groups["top_rope"][1], "top_rope")
    top_nodes = np.unique(groups["net_top"][1])
    interior = path[1:-1]
    assert np.isin(top_nodes, path).all()
    assert np.isin(path[[0, -1]], groups["anchors"][1]).all()
    # the roller is an interior anchor node of the path
    assert np.isin(interior, groups["anchors"][1]).sum() == (1 if g.roller else 0)


@pytest.mark.parametrize("kw,msg", [
    (dict(post_height=40.0), "posts too tall"),
    (dict(net_hanging_length=-1.0), "shorter than zero"),
    (dict(mesh_size=10.0), "larger than the post spacing"),
    (dict(n_posts=1), "n_posts"),
])
def test_bad_geometry_is_refused_before_gmsh(kw, msg, tmp_path):
    with pytest.raises(ValueError, match=msg):
        build_barrier(BarrierGeometry(**kw), str(tmp_path / "x.msh"))
    assert not (tmp_path / "x.msh").exists()


def test_ordered_path_rejects_branches():
    with pytest.raises(ValueError, match="branches"):
        ordered_path(np.array([[0, 1], [1, 2], [1, 3]]))
    assert ordered_path(np.array([[2, 3], [0, 1], [1, 2]])).tolist() == [0, 1, 2, 3]
