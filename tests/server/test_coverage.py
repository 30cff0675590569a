import numpy as np
import pytest

from vibrack.server.coverage import MISSED, OK, OVER, UNDER, CoverageGrid, Insertion, VibrationRules


def square(size_m):
    return np.array([[0, 0], [size_m, 0], [size_m, size_m], [0, size_m]], float)


def test_one_rod_covers_a_disc_of_radius_r():
    g = CoverageGrid(square(4.0), cell_m=0.02)
    g.add(Insertion("a", [[2.0, 2.0]], 20.0, [True]))
    area = g.counts[OK] * g.cell_area_m2
    assert area == pytest.approx(np.pi * 0.5**2, rel=0.02)
    k = g.kpis()
    assert k["missed_m2"] == pytest.approx(16.0 - area, rel=1e-6)
    assert k["dwell_in_window_pct"] == 100.0 and k["deep_enough_pct"] == 100.0


def test_statuses_follow_the_rules_and_overlaps_add():
    rules = VibrationRules(cell_min_s=15, cell_max_s=35)
    g = CoverageGrid(square(4.0), cell_m=0.05, rules=rules)
    g.add(Insertion("a", [[1.5, 2.0]], 10.0, [True]))  # under
    assert g.counts[UNDER] > 0 and g.counts[OK] == 0
    g.add(Insertion("b", [[1.5, 2.0]], 10.0, [True]))  # 20 s: ok
    assert g.counts[UNDER] == 0 and g.counts[OK] > 0
    g.add(Insertion("c", [[1.5, 2.0]], 20.0, [True]))  # 40 s: over
    assert g.counts[OVER] > 0 and g.counts[OK] == 0
    assert g.counts.sum() == g.inside.sum()  # the incremental counts stay exact
    st = g.status_raster()
    np.testing.assert_array_equal(np.bincount(st[st >= 0].ravel(), minlength=4), g.counts)


def test_a_rod_that_did_not_reach_depth_vibrates_nothing():
    g = CoverageGrid(square(4.0))
    g.add(Insertion("a", [[1.0, 1.0], [3.0, 3.0]], 20.0, [True, False]))
    assert g.counts[OK] * g.cell_area_m2 == pytest.approx(np.pi * 0.25, rel=0.05)
    assert g.kpis()["deep_enough_pct"] == 0.0


def test_cells_outside_the_outline_are_never_counted():
    tri = np.array([[0, 0], [4, 0], [0, 4]], float)
    g = CoverageGrid(tri, cell_m=0.05)
    g.add(Insertion("a", [[3.5, 3.5]], 20.0, [True]))  # outside the triangle
    assert g.counts[OK] == 0 and g.counts[MISSED] == g.inside.sum()


def test_spacing_kpi():
    g = CoverageGrid(square(6.0))
    g.add(Insertion("a", [[1.0, 1.0]], 20.0, [True]))
    g.add(Insertion("b", [[1.7, 1.0]], 20.0, [True]))  # 0.7 m <= 0.75
    g.add(Insertion("c", [[4.5, 4.5]], 20.0, [True]))  # isolated
    assert g.kpis()["spacing_ok_pct"] == pytest.approx(100 * 2 / 3)


def test_a_big_block_keeps_exact_counts_incrementally():
    g = CoverageGrid(np.array([[0, 0], [100, 0], [100, 30], [0, 30]], float), cell_m=0.05)
    rods = np.array([[x, y] for y in (10.0, 10.6) for x in (20.0, 20.8, 21.6)])
    for k in range(50):
        g.add(Insertion(str(k), rods + [k * 1.5, 0], 20.0, np.ones(6, bool)))
    st = g.status_raster()
    np.testing.assert_array_equal(np.bincount(st[st >= 0].ravel(), minlength=4), g.counts)
