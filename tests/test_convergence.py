"""`rockfall convergence` on the sphere-on-net demo (stopped at t = 0.3 s, the sphere in
contact with the net): refinement ladders in dt and in the net's mesh size h, each against its
finest run. The observed orders are reported, and the errors fall monotonically down the
ladders: in dt for every quantity (final position, max net deflection, final speed), in h for
the final rock position and speed. (The max nodal deflection of the off-centre impact is not
monotone in h: the peak lies between nodes, and the node nearest to it moves with the mesh.)

Measured (4 levels, see docs/validation.md "Convergence"): dt order ~1.4 in position and
speed, ~2.1 in the deflection; h order ~0.9-1.0 in position and speed."""
import csv
import math
import os

import pytest

from coupling.convergence import study

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "demos", "sphere_on_net.toml")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("conv")
    lines = []
    r = study(SCENE, ("dt", "h"), levels=4, out=str(out), sets=["time.end=0.3"], log=lines.append)
    return out, r, "\n".join(lines)


def _monotone(errs):
    return all(a > b > 0 for a, b in zip(errs, errs[1:]))


def test_outputs_and_report(results):
    out, r, text = results
    assert os.path.exists(out / "convergence.png") and os.path.getsize(out / "convergence.png") > 10000
    rows = list(csv.DictReader(open(out / "convergence.csv")))
    assert len(rows) == 8 and {row["param"] for row in rows} == {"dt", "h"}
    assert "observed order" in text and "compared at time.end" in text
    for p in ("dt", "h"):
        assert math.isfinite(r[p]["orders"]["position"][0])
        assert all(l["wall_time_s"] > 0 for l in r[p]["levels"])


def test_dt_ladder_converges_monotonically(results):
    _, r, _ = results
    lv = r["dt"]["levels"]
    for q in ("position", "deflection", "speed"):
        errs = [l["errors"][q] for l in lv]
        assert _monotone(errs), (q, errs)
        assert r["dt"]["orders"][q][0] > 0.8, (q, r["dt"]["orders"][q])
    assert math.isnan(r["dt"]["orders"]["rope_force"][0])     # no ropes in this scene


def test_h_ladder_converges_monotonically(results):
    _, r, _ = results
    lv = r["h"]["levels"]
    assert [l["label"] for l in lv] == ["divisions=4x4", "divisions=8x8", "divisions=16x16"]
    for q in ("position", "speed"):
        errs = [l["errors"][q] for l in lv]
        assert _monotone(errs), (q, errs)
        assert r["h"]["orders"][q][0] > 0.5, (q, r["h"]["orders"][q])


def test_barrier_dt_ladder_relaxes_the_dead_load_once(tmp_path):
    """A relaxing scene (T092 on a 2 m barrier mesh, 0.2 s): the dt ladder shares one dead
    load (relaxed once, in out/dead_load) and its errors fall down the ladder."""
    scene = os.path.join(ROOT, "demos", "t092.toml")
    lines = []
    r = study(scene, ("dt",), levels=3, out=str(tmp_path),
              sets=["barrier.mesh_size=2.0", "time.end=0.2"], log=lines.append)
    assert os.path.exists(tmp_path / "dead_load" / "deadload.npz")
    for k in range(3):
        s = __import__("json").load(open(tmp_path / f"dt_{k}" / "summary.json"))
        assert s["dead_load"]["initial_state"].endswith(os.path.join("dead_load", "deadload.npz"))
    lv = r["dt"]["levels"]
    assert lv[0]["errors"]["position"] > lv[1]["errors"]["position"] > 0
