"""The error budget (validation/error_budget.py): the force balance it measures is exact when the
exact solution is linear, its shares add up, and the quadratic boundary rows it reports are the
run's own (`fvcell.boundary_rows`, tested in tests/test_boundary_rows.py)."""
from validation.error_budget import budget, groups


def test_without_the_ring_the_force_balance_is_exact_and_the_budget_adds_up():
    flat = budget(1000, "total-stress", no_ring=True)
    assert flat["velocity_l2"] < 1e-11 and abs(flat["area_rate"]) < 1e-11
    r = budget(1000, "total-stress")
    assert abs(r["reconstruction"] + r["solve"] - r["area_rate"]) < 1e-12
    assert 1e-3 < r["area_rate"] < 5e-2   # the ring and the boundary planes: measured 2.05e-2 at 1020 cells
    # the quadratic rows' rate splits the same way: their reconstruction of the exact cell values
    # plus the same solve error carried by them; both smaller than the plane's at this size
    assert abs(r["quadratic_area_rate"]) < 0.5 * abs(r["area_rate"])
    assert abs(r["quadratic_reconstruction"]) < 0.5 * abs(r["reconstruction"])


def test_the_spread_is_summarised_per_group_of_close_sizes():
    assert groups([4500, 900, 950, 1800, 2000, 1200, 6000]) == [[900, 950, 1200], [1800, 2000], [4500, 6000]]
