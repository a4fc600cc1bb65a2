"""Lesson 9, exercise 3: the trade between time and error.

The bench (``volgi bench``) times every method and setting and scores it
against ground truth. A run is worth considering only if no other run is at
least as fast *and* at least as accurate (and better in one): those runs form
the *Pareto front*. Given a time budget per frame, the setting to choose is
the most accurate run that fits. Failed runs have a NaN or infinite time or
error; they are never chosen.

Check it: ``volgi lesson check 9 .`` in this folder.
"""
import numpy as np


def pareto_front(times, errors):
    """Indices of the runs no other run beats.

    Parameters
    ----------
    times, errors : ndarray, (n,)
        Seconds per frame and error of each run.

    Returns
    -------
    list of int
    """
    # TODO
    raise NotImplementedError("pareto_front")


def choose_setting(times, errors, budget):
    """Index of the most accurate run taking at most ``budget`` seconds (at equal
    error, the faster), or None when none fits."""
    # TODO
    raise NotImplementedError("choose_setting")
