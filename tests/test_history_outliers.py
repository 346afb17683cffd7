"""The history stack's outlier rule (companion/estimation/history.py): a window far from the
fit of the others is held out, and dropped unless more follow (then the vehicle changed);
one that entered before the stack could judge is screened out once it can.

The regression here is a small noisy one, ``b = y θ + n`` with ``y`` 3×2 and Gaussian ``n``:
the rule sees only windows, so its statistics are those of any regression.
"""

from __future__ import annotations

import numpy as np

from companion.estimation.history import (DECISIVE_STREAK_RATIO, UNJUDGED_STREAK_WINDOWS,
                                         HistoryConfig, HistoryStack,
                                         outlier_score)

THETA = np.array([1.5, -0.7])
NOISE_STD = 0.01
GROSS = 50 * NOISE_STD  # an event the model does not have: 50 σ, ten times the threshold's reach


def window(rng, error=0.0):
    y = rng.standard_normal((3, 2))
    b = y @ THETA + NOISE_STD * rng.standard_normal(3)
    b[0] += error
    return y, b


def filled(cfg, rng, n=20):
    stack = HistoryStack.empty(cfg, 3, 2)
    for k in range(n):
        stack, _ = stack.offer(*window(rng), float(k), cfg)
    return stack


def fit(stack):
    return np.linalg.solve(stack.s_yy, stack.s_yb)


def test_a_gross_window_is_held_out_and_dropped():
    cfg = HistoryConfig(size=20, selection="fifo")
    rng = np.random.default_rng(4)
    stack = filled(cfg, rng)
    before = stack.s_yb.copy()
    stack, changed = stack.offer(*window(rng, GROSS), 20.0, cfg)
    assert not changed and stack.disagreeing == 1
    np.testing.assert_array_equal(stack.s_yb, before)  # not in the stack
    stack, changed = stack.offer(*window(rng), 21.0, cfg)
    assert not changed and stack.disagreeing == 0 and stack.flushes == 0
    assert 20.0 not in stack.times  # dropped for good: the next window replaced the oldest
    assert 21.0 in stack.times


def test_without_the_rule_the_gross_window_enters_and_biases_the_fit():
    rng_on, rng_off = np.random.default_rng(5), np.random.default_rng(5)
    on = HistoryConfig(size=20, selection="fifo")
    off = HistoryConfig(size=20, selection="fifo", reject_outliers=False)
    kept, taken = filled(on, rng_on), filled(off, rng_off)
    kept, _ = kept.offer(*window(rng_on, GROSS), 20.0, on)
    taken, _ = taken.offer(*window(rng_off, GROSS), 20.0, off)
    err_on = np.max(np.abs(fit(kept) - THETA))
    err_off = np.max(np.abs(fit(taken) - THETA))
    assert 20.0 in taken.times and 20.0 not in kept.times
    assert err_off > 3 * err_on


def test_clean_noisy_windows_are_rarely_held_out():
    """False alarms: with Gaussian noise a window's residual exceeds three times the stack's
    RMS in about 1e-4 of windows (χ² with 3 degrees of freedom above 27, with the fitted
    stack's scale); allow 1 % over 2000 windows."""
    cfg = HistoryConfig(size=20, selection="fifo")
    rng = np.random.default_rng(6)
    stack = filled(cfg, rng)
    held = 0
    for k in range(2000):
        stack, changed = stack.offer(*window(rng), 20.0 + k, cfg)
        assert not changed
        held += stack.disagreeing > 0
    assert held <= 20


def test_a_window_that_entered_before_the_stack_could_judge_is_screened_out():
    """Right after a restart the stack holds two windows and cannot tell a bad one (a ground
    touch, a knock) from a good one; once it can, the bad one goes."""
    cfg = HistoryConfig(size=20)
    rng = np.random.default_rng(7)
    stack = HistoryStack.empty(cfg, 3, 2)
    stack, _ = stack.offer(*window(rng, GROSS), 0.0, cfg)
    for k in range(1, 10):
        stack, _ = stack.offer(*window(rng), float(k), cfg)
    assert stack.outliers == 1 and 0.0 not in stack.times
    np.testing.assert_allclose(fit(stack), THETA, atol=5 * NOISE_STD)


def test_a_lasting_change_still_restarts_the_stack():
    cfg = HistoryConfig(size=20, selection="fifo", flush_windows=3)
    rng = np.random.default_rng(8)
    stack = filled(cfg, rng)
    flags = []
    for k in range(3):
        stack, changed = stack.offer(*window(rng, GROSS), 20.0 + k, cfg)
        flags.append(changed)
    assert flags == [False, False, True]
    assert stack.flushes == 1 and stack.count == cfg.flush_windows - 1


def test_a_full_stacks_lasting_streak_is_a_change_even_where_change_is_not_asked_for():
    """The inertia's stack does not ask for change detection (a pickup on the centre of
    mass leaves the inertia as it was); a streak on its full stack is a change all the same,
    and a young stack's streak enters it instead (its fit disagrees with each new kind of
    motion)."""
    cfg = HistoryConfig(size=20, selection="fifo", flush_windows=3)
    rng = np.random.default_rng(10)
    full = filled(cfg, rng)
    for k in range(3):
        full, changed = full.offer(*window(rng, GROSS), 20.0 + k, cfg, False)
    assert changed and full.flushes == 1 and full.count == cfg.flush_windows - 1
    young = filled(cfg, rng, n=10)
    for k in range(3):
        young, changed = young.offer(*window(rng, GROSS), 10.0 + k, cfg, False)
    assert not changed and young.flushes == 0
    assert young.count == 11 and 12.0 in young.times  # the streak's third window entered


def test_a_window_that_outweighs_a_young_stack_is_held_out_however_well_it_fits():
    """A stack restarted by a pickup is a few windows; the recovery's windows, 20 times its
    excitation, have a leverage beyond what it can judge (and a prediction interval as wide),
    so they are held out like any disagreeing window, not let in to decide the fit alone:
    the Crazyflie pickups whose inertia went to −0.03 times the truth. Their third in a row
    enters (a young stack's streak, above)."""
    cfg = HistoryConfig(size=20, selection="fifo", flush_windows=3)
    rng = np.random.default_rng(12)
    young = filled(cfg, rng, n=5)
    big = np.array([[0.0, 20.0], [0.0, -20.0], [0.0, 20.0]])  # along θ's 2nd axis only
    for k in range(2):
        young, changed = young.offer(big, big @ THETA, 5.0 + k, cfg, False)
        assert not changed and young.disagreeing == k + 1 and young.count == 5
    young, changed = young.offer(big, big @ THETA, 7.0, cfg, False)
    assert not changed and young.count == 6 and 7.0 in young.times


def test_a_full_stacks_streak_barely_over_the_threshold_enters_it_instead_of_restarting_it():
    """A full stack's streak restarts it only if every window of it is decisive
    (DECISIVE_STREAK_RATIO times the threshold; a pickup's are 10-10⁴ times it): three
    windows 1.2-1.9 times over, on a vehicle that did not change, enter the stack as a young
    stack's streak does, its fit and memory kept (restarted, the stack would trust nothing
    for the next dozen windows)."""
    cfg = HistoryConfig(size=20, selection="fifo", flush_windows=3)
    rng = np.random.default_rng(14)
    full = filled(cfg, rng)
    scores = []
    for k in range(3):
        y, b = window(rng)
        # b off by 1.5 times the disagreement threshold along the window's first row
        b = b.copy()
        for _ in range(20):
            score = outlier_score(full.ys, full.bs, full.count, -1, y, b, cfg.flush_ratio,
                                  cfg.flush_min)
            if 1.2 <= score <= 1.9:
                break
            b[0] += (1.5 - score) * 0.02
        scores.append(score)
        full, changed = full.offer(y, b, 20.0 + k, cfg, False)
        assert not changed
    assert all(1.0 < s < DECISIVE_STREAK_RATIO for s in scores)
    assert full.flushes == 0 and full.count == 20 and 22.0 in full.times


def test_a_full_stacks_streak_it_cannot_judge_is_held_out_until_it_can():
    """Windows that outweigh a full stack (infinite score: a gust and its recovery, 20 times a
    loop's excitation) are not evidence that the vehicle changed: however many follow, up to
    UNJUDGED_STREAK_WINDOWS, the stack holds them out, keeps its fit and its memory, and
    drops them when a window agrees again. A window it can judge and that disagrees
    decisively (a pickup's, once the vehicle flies quietly again) still restarts it."""
    cfg = HistoryConfig(size=20, selection="fifo", flush_windows=3, memory_s=100.0)
    rng = np.random.default_rng(16)
    full = filled(cfg, rng, n=25)  # five windows in the memory
    before = fit(full)
    big = np.array([[0.0, 50.0], [0.0, -50.0], [0.0, 50.0]])  # beyond 20 windows' reach
    for k in range(UNJUDGED_STREAK_WINDOWS - 1):
        full, changed = full.offer(big, big @ THETA + 0.5, 25.0 + k, cfg, False)
        assert not changed and full.disagreeing == k + 1
    assert full.flushes == 0 and full.count == 20 and full.memory_yy is not None
    np.testing.assert_array_equal(fit(full), before)  # not one of them entered
    full, changed = full.offer(*window(rng), 40.0, cfg, False)  # agrees: the streak ends
    assert not changed and full.disagreeing == 0 and full.flushes == 0
    for k in range(2):
        full, _ = full.offer(big, big @ THETA + 0.5, 41.0 + k, cfg, False)
    full, changed = full.offer(*window(rng, GROSS), 43.0, cfg, False)  # judged, decisive
    assert changed and full.flushes == 1
