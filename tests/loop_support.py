"""The closed-loop check of a reach controller, shared by the tests of the bundled problems."""

from __future__ import annotations

import numpy as np

from symctl.use.simulate import simulate


def check_closed_loop(ctl, n_runs: int, policy: str, seed: int) -> None:
    """Draw `n_runs` states from dom C_c, simulate, and check the guarantee from the states."""
    rng = np.random.default_rng(seed)
    x0 = ctl.sample(n_runs, rng)
    res = simulate(ctl, x0, 30 if ctl.stays else 0, policy, rng)   # >= every bound
    assert res.bound is not None and res.entered is not None
    bound = ctl.values_of(x0)
    assert np.array_equal(res.bound, bound) and (bound >= 0).all()
    names = ctl.state_names
    spec = ctl.specification
    t_lo = np.array([spec.target.bounds(i)[0] if spec.target.bounds(i) else -np.inf
                     for i in range(ctl.n_states)])
    t_hi = np.array([spec.target.bounds(i)[1] if spec.target.bounds(i) else np.inf
                     for i in range(ctl.n_states)])
    states = res.states                                           # (steps + 1, runs, n)
    recorded = ~np.isnan(states).any(axis=2)
    in_t = ((states >= t_lo) & (states <= t_hi)).all(axis=2) & recorded
    x_ok = ((states >= ctl.problem.x_lo) & (states <= ctl.problem.x_hi)).all(axis=2)
    assert (x_ok | ~recorded).all(), "a run left X"
    for o in spec.obstacles:
        lo = np.full(len(names), -np.inf)
        hi = np.full(len(names), np.inf)
        lo[list(o.states)], hi[list(o.states)] = o.lo, o.hi
        assert not (((states >= lo) & (states <= hi)).all(axis=2) & recorded).any(), o.label
    steps = np.arange(states.shape[0])[:, None]
    first = np.where(in_t.any(axis=0), in_t.argmax(axis=0), -1)
    assert (first >= 0).all() and (first <= bound).all(), "a run missed T within its bound"
    assert np.array_equal(first, res.entered)
    if ctl.stays:   # in T at every step from the bound on, to the end
        late = steps >= bound[None, :]
        assert (in_t | ~late).all(), "a run left T after its bound"
        assert recorded.all() and res.steps >= bound.max() + 20
    else:           # ended at a target cell, within the bound
        assert res.done_step is not None and ((res.done_step >= 0) & (res.done_step <= bound)).all()
    assert (res.fail_step < 0).all(), [res.reason[r] for r in np.flatnonzero(res.fail_step >= 0)]
