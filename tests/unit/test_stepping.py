"""The adaptive load stepping (``solver/stepping.py``): growth, cutback, milestones, and
the hold of ``ceiling`` after a failure."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dolfinx_preform.solver.stepping import StepControl


def _control(**kw) -> StepControl:
    args = {"end": 1.0, "initial": 0.01, "min_step": 1e-4, "max_step": 0.2}
    return StepControl(**(args | kw))


def test_after_a_failure_the_increments_are_held_to_the_ceiling_which_rises():
    ctl = _control(ceiling=0.9, ceiling_rise=1.02)
    ctl.accept(ctl.next_target(), iterations=3)  # easy: 0.01 → 0.015
    assert ctl.step == pytest.approx(0.015)
    assert ctl.reject()  # 0.015 failed: the retry takes 0.0075, the hold is 0.0135
    assert ctl.step == pytest.approx(0.0075) and ctl.cap == pytest.approx(0.0135)
    ctl.accept(ctl.next_target(), iterations=3)  # 1.5 · 0.0075 = 0.01125, inside the hold
    assert ctl.step == pytest.approx(0.01125)
    ctl.accept(ctl.next_target(), iterations=3)  # 1.5 · 0.01125 held to 0.0135 · 1.02
    assert ctl.step == pytest.approx(0.0135 * 1.02)
    ctl.accept(ctl.next_target(), iterations=3)
    assert ctl.step == pytest.approx(0.0135 * 1.02**2)


def test_without_a_ceiling_a_failure_leaves_no_hold():
    ctl = _control()
    ctl.accept(ctl.next_target(), iterations=3)
    assert ctl.reject() and ctl.cap is None
    ctl.accept(ctl.next_target(), iterations=3)
    ctl.accept(ctl.next_target(), iterations=3)
    assert ctl.step == pytest.approx(0.0075 * 1.5**2)


#: a run of the load loop: each item an attempt that converges in that many iterations,
#: or fails (None)
_ATTEMPTS = st.lists(st.one_of(st.none(), st.integers(1, 12)), min_size=1, max_size=60)
#: output levels the steps must land on (they shorten or stretch an attempt)
_MILESTONES = st.lists(st.floats(0.001, 0.999), max_size=6)


@given(_ATTEMPTS, _MILESTONES, st.floats(0.05, 1.0), st.floats(1.0, 1.5))
def test_the_hold_only_stops_growth_and_wears_off(attempts, milestones, ceiling, rise):
    """c below the cutback (0.5) included: the hold then never shrinks the retry."""
    ctl = _control(ceiling=ceiling, ceiling_rise=rise, easy_iterations=5, milestones=milestones)
    for its in attempts:
        if ctl.done:
            break
        if its is None:
            failed = ctl.step
            if not ctl.reject():
                break
            assert ctl.cap == pytest.approx(ceiling * failed)
            continue
        target = ctl.next_target()
        taken, before, cap = target - ctl.load, ctl.step, ctl.cap
        ctl.accept(target, its)
        assert before * (1 - 1e-12) <= ctl.step <= ctl.max_step  # never shrunk
        assert ctl.step >= ctl.min_step
        if cap is not None:
            assert ctl.step <= max(cap, taken, before) * (1 + 1e-12)
            if ctl.cap is None:
                assert cap * rise >= ctl.max_step  # dropped once it reached max_step
            else:
                assert ctl.cap == pytest.approx(cap * rise) and ctl.cap < ctl.max_step


@given(_MILESTONES, st.floats(0.05, 1.0), st.floats(1.0, 1.5), st.integers(0, 5))
def test_a_run_with_a_hold_reaches_its_end(milestones, ceiling, rise, failures):
    """However tight the hold (rise 1: it never wears off), attempts that converge carry
    the load to the end, landing on every milestone."""
    ctl = _control(ceiling=ceiling, ceiling_rise=rise, milestones=milestones)
    for _ in range(failures):
        assert ctl.reject()
    landed = []
    for _ in range(100_000):
        if ctl.done:
            break
        target = ctl.next_target()
        ctl.accept(target, iterations=3)
        landed.append(target)
    assert ctl.done
    for m in ctl.milestones:
        assert min(abs(x - m) for x in landed) <= 1e-12


@given(st.lists(st.integers(1, 12), min_size=1, max_size=40), st.floats(0.05, 1.0))
def test_a_ceiling_changes_nothing_until_a_step_fails(iterations, ceiling):
    held, free = _control(ceiling=ceiling, ceiling_rise=1.02), _control()
    for its in iterations:
        if free.done:
            break
        target = free.next_target()
        assert held.next_target() == target
        free.accept(target, its)
        held.accept(target, its)
        assert held.step == free.step and held.cap is None
