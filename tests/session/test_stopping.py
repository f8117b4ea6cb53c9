"""The stopping rules: closed estimates, planes without a cut, u relative to sigma_f."""

import numpy as np
import pytest

from posecom.session.stopping import check_stop, surface_closed


def _grid(inside_box=True):
    g = np.ones((6, 6, 6))
    g[2:4, 2:4, 0:3] = -1.0  # an object standing on the floor (z index 0)
    if not inside_box:
        g[2:4, 2:4, 5] = -1.0  # ... that runs into the ceiling
    return g


def test_surface_closed_ignores_the_floor_only():
    assert surface_closed(_grid())
    assert not surface_closed(_grid(inside_box=False))
    g = _grid()
    g[0, 3, 2] = 0.0  # on a wall: 0 is not outside
    assert not surface_closed(g)


def test_coverage_rule():
    closed = _grid()
    u = np.array([0.05, 0.1])
    assert check_stop(u, 1.0, closed, 0.15) == (True, "")
    stop, why = check_stop(u, 0.5, closed, 0.15)  # relative 0.1 and 0.2: not yet
    assert not stop and why == ("u / sigma_f of 1 candidate wrap at or above the threshold "
                                "0.15 (the largest 0.200)")
    stop, why = check_stop(np.array([0.05, np.nan]), 1.0, closed, 0.15)
    assert not stop and why == "the planes of 1 candidate wrap do not cut the estimate"
    stop, why = check_stop(u, 1.0, _grid(inside_box=False), 0.15)
    assert not stop and "walls" in why


def test_coverage_rule_refuses_a_fit_pinned_at_the_sigma_f_bound():
    closed, u = _grid(), np.array([0.05, 0.1])
    assert check_stop(u, 1.0, closed, 0.15, sigma_f_max=2.0) == (True, "")
    # u / sigma_f = 0.05 would pass, but sigma_f sits at its bound: an overfit
    stop, why = check_stop(u, 2.0, closed, 0.15, sigma_f_max=2.0)
    assert not stop and "upper bound" in why
    assert check_stop(u, 2.0, closed, 0.15) == (True, "")  # no bound given: not checked
    assert check_stop(u, 2.0, closed, 0.15, "paper", sigma_f_max=2.0) == (True, "")
    from posecom.session.stopping import why_not_known

    assert "upper bound" in why_not_known(u, [True, True], 2.0, closed, 0.15,
                                          sigma_f_max=2.0)


def test_coverage_rule_refuses_an_estimate_far_from_its_contacts():
    from posecom.session.stopping import why_not_known
    from posecom.session.support import UNSUPPORTED_SHARE

    closed, u = _grid(), np.array([0.05, 0.1])
    assert check_stop(u, 1.0, closed, 0.15, unsupported=UNSUPPORTED_SHARE) == (True, "")
    assert check_stop(u, 1.0, closed, 0.15, unsupported=float("nan")) == (True, "")
    stop, why = check_stop(u, 1.0, closed, 0.15, unsupported=0.123)
    assert not stop and why == ("12.3 % of the estimate's surface is far from every contact "
                                "(low confidence)")
    # an earlier unmet condition is the reason given; the paper's rule does not look
    assert "sigma_f" in check_stop(u, 0.5, closed, 0.15, unsupported=0.5)[1]
    assert check_stop(u, 1.0, closed, 0.15, "paper", unsupported=0.5) == (True, "")
    # given as a function, it is called only when the rule reaches that condition
    calls = []
    share = lambda: calls.append(1) or 0.2  # noqa: E731
    assert not check_stop(u, 0.5, closed, 0.15, unsupported=share)[0] and not calls
    assert "low confidence" in check_stop(u, 1.0, closed, 0.15, unsupported=share)[1]
    assert calls == [1]
    assert "low confidence" in why_not_known(u, [True, True], 1.0, closed, 0.15,
                                             unsupported=0.2)


def test_paper_rule_ignores_planes_without_a_cut_and_uses_absolute_u():
    u = np.array([0.05, np.nan])
    assert check_stop(u, 0.01, _grid(inside_box=False), 0.15, "paper") == (True, "")
    assert not check_stop(np.array([np.nan]), 1.0, _grid(), 0.15, "paper")[0]
    with pytest.raises(ValueError, match="stop rule"):
        check_stop(u, 1.0, _grid(), 0.15, "soon")


def test_why_not_known_counts_wrapped_planes_without_a_cut_as_known():
    from posecom.session.stopping import why_not_known

    closed = np.ones((4, 4, 4))
    closed[1:3, 1:3, 0:3] = -1.0  # inside, off the walls and the ceiling
    u = np.array([0.01, np.nan, 0.02])
    assert why_not_known(u, [True, True, True], 1.0, closed, 0.15) == ""
    assert why_not_known(u, [True, False, True], 1.0, closed, 0.15) == \
        "the planes of 1 candidate wrap do not cut the estimate"
    assert why_not_known(np.array([0.01, 0.2]), [True, True], 1.0, closed, 0.15) == (
        "u / sigma_f of 1 candidate wrap at or above the threshold 0.15 (the largest 0.200); "
        "all of them wrapped already")
    # which of them more wraps can still reach: the unwrapped ones
    assert why_not_known(np.array([0.3, 0.2, 0.1]), [True, False, True], 1.0, closed, 0.15) \
        == ("u / sigma_f of 2 candidate wraps at or above the threshold 0.15 (the largest "
            "0.300); 1 of them wrapped already")
    assert why_not_known(np.array([0.3, 0.2]), [False, False], 1.0, closed, 0.15).endswith(
        "(the largest 0.300)")
    open_ = closed.copy()
    open_[0, 0, 0] = -1.0
    assert "walls" in why_not_known(u, [True, True, True], 1.0, open_, 0.15)


def test_reads_wrapped_u_only_where_the_reason_depends_on_them():
    from posecom.session.stopping import reads_wrapped_u, why_not_known

    closed = np.ones((4, 4, 4))
    closed[1:3, 1:3, 0:3] = -1.0
    open_ = closed.copy()
    open_[0, 0, 0] = -1.0
    wrapped = np.array([True, False, True])
    assert reads_wrapped_u(np.array([np.nan, 0.01, np.nan]), wrapped, closed)
    assert not reads_wrapped_u(np.array([np.nan, 0.01, np.nan]), wrapped, open_)
    assert not reads_wrapped_u(np.array([np.nan, np.nan, np.nan]), wrapped, closed)
    assert reads_wrapped_u(np.array([np.nan, np.nan, np.nan]), wrapped, open_, "paper")
    left_cut = np.array([np.nan, 0.01, np.nan])
    assert reads_wrapped_u(left_cut, wrapped, closed, sigma_f=0.5, sigma_f_max=1.0)
    assert not reads_wrapped_u(left_cut, wrapped, closed, sigma_f=1.0, sigma_f_max=1.0)
    reasons = {why_not_known(np.where(wrapped, v, left_cut), wrapped, 1.0, closed, 0.15,
                             sigma_f_max=1.0) for v in (np.nan, 0.0, 0.9)}
    assert reasons == {"the fit's sigma_f is at its upper bound (an overfit)"}
    # where it does not read them, any u of the wrapped planes gives the same reason
    for grid, u in ((open_, [np.nan, 0.01, np.nan]), (closed, [np.nan, np.nan, np.nan])):
        u = np.array(u)
        reasons = {why_not_known(np.where(wrapped, v, u), wrapped, 1.0, grid, 0.15)
                   for v in (np.nan, 0.0, 0.9)}
        assert len(reasons) == 1
