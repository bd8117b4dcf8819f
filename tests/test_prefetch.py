"""The force balance's prefetch (`simulation.ForceBalanceFlow.prefetch`): the viscous operator's
values for a step's new geometry are computed in a second thread beside the transport. It must
change nothing but the time: the same levels bit for bit, the values of the mesh's new geometry."""
import numpy as np

from fvcell.simulation import initial_stepper, make_setup


def _stepper(prefetch: bool):
    setup = make_setup("paper-uniform", cells=1000, t_end=1.0, dt=1e-3, rtol=0.0, scheme="sbdf2")
    st = initial_stepper(setup)
    if not prefetch:
        st.flow.prefetch = lambda geom: None
    return st


def test_a_run_with_the_prefetch_equals_one_without_bit_for_bit():
    a, b = _stepper(True), _stepper(False)
    for _ in range(25):
        a.step()
        b.step()
    for name in ("points", "rho_a", "rho_m"):
        assert np.array_equal(getattr(a.level, name), getattr(b.level, name)), name
    assert np.array_equal(a.flow_now().vertex, b.flow_now().vertex)


def test_the_prefetch_computes_the_new_geometrys_values():
    st = _stepper(True)
    st.step()
    trial = st.attempt()
    stress = st.flow.balance.stress
    st.flow._wait()
    assert stress._geom is trial.level.geom is st.mesh.geom   # for the step's new mesh, not the old level's
    fresh = stress.op.data(trial.level.geom, stress.weights(trial.level.geom), sign=-1.0)
    assert np.array_equal(stress.values(trial.level.geom), fresh)
    st.reject()


def test_an_error_in_the_prefetch_thread_surfaces_at_the_next_flow():
    import threading

    import pytest

    st = _stepper(True)
    st.step()
    stress = st.flow.balance.stress
    values = stress.values

    def failing(geom):
        if threading.current_thread() is not threading.main_thread():
            raise RuntimeError("boom in the prefetch")
        return values(geom)

    stress.values = failing
    st.accept(st.attempt())   # the prefetch of this step's geometry fails in its thread
    with pytest.raises(RuntimeError, match="boom in the prefetch"):
        st.flow_now()
