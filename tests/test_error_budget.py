"""The error budget (validation/error_budget.py): the force balance it measures is exact when the
exact solution is linear, its shares add up, and the quadratic boundary rows it reports are the
run's own (`fvcell.boundary_rows`, tested in tests/test_boundary_rows.py); the FEM reference's
velocity at t = 0 converges as P1 does, and the ring moved to the area radius is the better for it."""
from validation.error_budget import budget, groups, order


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


def test_the_t0_velocity_beside_fem_and_with_the_ring_at_the_area_radius():
    rows = [budget(n, "total-stress") for n in (1000, 4000)]
    # P1 FEM on its own mesh: second order in h (measured 2.10 over 1k-20k), ~1e-2 at 1k
    assert 1.7 < order(rows, "fem_velocity_l2") < 2.6
    assert 3e-3 < rows[0]["fem_velocity_l2"] < 3e-2
    # the ring's vertices moved out so that its polygon holds pi l^2: its chords then straddle
    # r = l, and the velocity error falls (measured 0.59 and 0.30 of the unmoved at 1k and 4k)
    for r in rows:
        assert r["ring_moved_velocity_l2"] < 0.7 * r["velocity_l2"]
    assert rows[1]["ring_moved_velocity_l2"] < 0.4 * rows[1]["velocity_l2"]
