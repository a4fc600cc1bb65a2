"""Lesson 9, exercise 3, worked: the Pareto front and a choice within a budget."""
import numpy as np


def pareto_front(times, errors):
    """Sorted by time (then error), a run is on the front when it is more
    accurate than every faster one; failed runs are skipped."""
    t, e = np.asarray(times, float), np.asarray(errors, float)
    ok = np.flatnonzero(np.isfinite(t) & np.isfinite(e))
    front, best = [], np.inf
    for i in sorted(ok, key=lambda i: (t[i], e[i])):
        if e[i] < best:
            front.append(int(i))
            best = e[i]
    return front


def choose_setting(times, errors, budget):
    """The lowest error among runs within the budget (the faster at a tie)."""
    t, e = np.asarray(times, float), np.asarray(errors, float)
    fits = np.flatnonzero(np.isfinite(t) & np.isfinite(e) & (t <= budget))
    if fits.size == 0:
        return None
    return int(min(fits, key=lambda i: (e[i], t[i])))
