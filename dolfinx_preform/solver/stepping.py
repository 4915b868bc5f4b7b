"""Adaptive load stepping: grow after easy steps, cut back after failures, hit milestones.

A small object in the manner of FESTIM's ``Stepsize``: the load loop asks for the next
increment, reports how the step went, and never steps over a milestone (an output level
the run must land on exactly).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["StepControl"]


@dataclass
class StepControl:
    """Load-increment control on a load parameter running from ``start`` to ``end``.

    Attributes:
        initial, min_step, max_step: increments (load units).
        growth: factor after a step that converged in <= ``easy_iterations``.
        cutback: factor after a failed step.
        milestones: load levels to land on exactly (``end`` is always one).
        ceiling: after a failed attempt, the growth of the steps that follow stops at
            ``cap`` = ``ceiling`` times the increment at the failure (``step``: the
            attempt's, unless a milestone shortened or stretched the attempt, as for
            ``cutback``), so that it does not take them straight back to the size that
            failed; the hold only stops growth, it never shrinks an increment (with
            ``ceiling`` at or below ``cutback`` the steps stay at the retry's size, not
            growing at all, until the hold has risen past it); 0: off.
        ceiling_rise: the factor ``cap`` rises by with each converged step (>= 1; 1: the
            hold lasts until the next failure), so that it wears off: once it reaches
            ``max_step`` it is dropped. A new failure sets a new cap.
    """

    end: float
    initial: float
    min_step: float
    max_step: float
    growth: float = 1.5
    cutback: float = 0.5
    easy_iterations: int = 5
    milestones: list[float] = field(default_factory=list)
    start: float = 0.0
    ceiling: float = 0.0
    ceiling_rise: float = 1.02

    def __post_init__(self):
        self.load = self.start
        self.step = min(self.initial, self.max_step)
        self.milestones = sorted(
            {m for m in self.milestones if self.start < m < self.end} | {self.end}
        )
        self._tol = 1e-12 * max(1.0, abs(self.end))
        #: the largest increment allowed after the last failure (None: no hold)
        self.cap: float | None = None

    @property
    def done(self) -> bool:
        return self.load >= self.end - self._tol

    def next_target(self) -> float:
        """The load level of the next attempt (clamped to the next milestone)."""
        target = self.load + self.step
        for m in self.milestones:
            if m > self.load + self._tol:
                if target >= m - self._tol or m - target < 0.25 * self.step:
                    target = m  # land on it, and avoid a sliver of a step just before it
                break
        return target

    def accept(self, target: float, iterations: int):
        """Record a converged step to ``target``; maybe grow the increment."""
        taken, before = target - self.load, self.step
        self.load = target
        if iterations <= self.easy_iterations:
            self.step = min(self.max_step, max(self.step, taken) * self.growth)
        else:
            self.step = min(self.max_step, max(self.step, taken))
        if self.cap is not None:  # stops the growth only: never below the last increment
            self.step = min(self.step, max(self.cap, taken, before))
            self.cap *= self.ceiling_rise
            if self.cap >= self.max_step:
                self.cap = None  # worn off

    def reject(self, suggested: float | None = None) -> bool:
        """Record a failed attempt; return False when the step fell below ``min_step``.

        The next increment is ``cutback`` times the last one, or ``suggested`` when the
        caller knows better (e.g. a secant estimate of where a constraint is met) and it
        is smaller than that.
        """
        if self.ceiling > 0:
            self.cap = self.ceiling * self.step
        step = self.step * self.cutback
        if suggested is not None and 0.0 < suggested < step:
            step = suggested
        self.step = step
        return self.step >= self.min_step * (1 - 1e-9)

    def is_milestone(self, load: float) -> bool:
        return any(abs(load - m) <= self._tol for m in self.milestones)
