"""The return mapping's status names the solver that gave the state, and every solver gives
the same unique state (structure_fenicsx.sliding_cable.return_mapping)."""
import math

import numpy as np
import pytest

from structure_fenicsx.sliding_cable import ReturnMapStatus, SlidingCable

E_R, A_R, RHO = 1.13e11, 1.645e-4, 7850.0


def _rope(max_iter=None, max_active_set=None):
    """A taut rope over two friction nodes (mu 0.25, 60 deg turns), 1 % prestretched."""
    X = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.5, math.sqrt(0.75), 0], [2.5, math.sqrt(0.75), 0]])
    L = np.linalg.norm(np.diff(X, axis=0), axis=1).sum() / 1.01
    cab = SlidingCable(X, E_R, A_R, RHO, mu=0.25, unstretched_length=L)
    if max_iter is not None:
        cab.max_iter = max_iter
    if max_active_set is not None:
        cab.max_active_set = max_active_set
    return X, cab


@pytest.mark.parametrize("max_iter,max_active_set,status", [
    (None, None, ReturnMapStatus.NEWTON),
    (0, None, ReturnMapStatus.ACTIVE_SET),
    (0, 0, ReturnMapStatus.DUAL_DP),
])
def test_each_solver_path_is_named_and_gives_the_unique_state(max_iter, max_active_set, status):
    """Pulling one end 2 cm makes both nodes slip (the tension ratio at the stuck state is far
    beyond the limit): with the Newton and then also the active-set iteration switched off,
    the fallback that ran is the status, and the slipped state is the default solver's to
    1e-12 m (the KKT tolerance 1e-10 in log-tension is ~1e-12 m of rope here)."""
    X, ref = _rope()
    _, cab = _rope(max_iter, max_active_set)
    x = X.copy()
    x[-1, 0] += 0.02
    ref.update(x)
    cab.update(x)
    assert cab.last_status is status and cab.last_status.converged
    assert np.all(cab.slip_state == -1)        # rope moves into the chains towards the pulled end
    assert np.allclose(cab.chain_unstretched_lengths, ref.chain_unstretched_lengths,
                       rtol=0, atol=1e-12)
    assert cab.n_fallback == (1 if status is ReturnMapStatus.DUAL_DP else 0)
    assert cab.n_not_converged == 0 and cab.n_kept_state == 0


def test_status_order_and_convergence():
    assert list(ReturnMapStatus) == sorted(ReturnMapStatus)
    assert [s.converged for s in ReturnMapStatus] == [True, True, True, False, False]
