"""Numbers of the tests and benchmarks: central differences, duration percentiles."""

import numpy as np


def central_difference(function, theta, h):
    """
    Return the central finite difference of `function` at theta (m,), on a last axis.

    (f(theta + h e_i) - f(theta - h e_i)) / 2h for each i: error O(h^2).
    """
    columns = []
    for i in range(theta.size):
        step = np.zeros_like(theta)
        step[i] = h
        columns.append((function(theta + step) - function(theta - step)) / (2 * h))
    return np.stack(columns, axis=-1)


def percentiles(values_s):
    """Return the count and p50, p99, mean and max [ms] of durations `values_s` [s]."""
    if not len(values_s):
        return {'n': 0}
    values_ms = np.asarray(values_s) * 1e3
    return {'n': int(values_ms.size), 'p50_ms': float(np.percentile(values_ms, 50)),
            'p99_ms': float(np.percentile(values_ms, 99)), 'mean_ms': float(values_ms.mean()),
            'max_ms': float(values_ms.max())}
