"""Independent steady (k = 0) cascade solution by Mach-wave tracing in one passage.

Linear steady supersonic flow in the passage between blade 0 (y = 0, 0 <= x <= 1) and blade 1
(y = h, a <= x <= a + 1) is a sum of upward waves f(x - beta y) and downward waves
g(x + beta y), with p/(rho U^2) = f + g and v/U = beta (f - g).  Walls reflect (v = V), the open
parts of y = 0 and y = h connect to the neighbouring passages through the phase condition.
Nothing here shares code with the solver.
"""
import sys

import numpy as np

sys.setrecursionlimit(20000)


def steady_moment(mach, stagger_deg, gap, x0, sigma, n=20001):
    beta = np.sqrt(mach ** 2 - 1)
    xi = np.radians(stagger_deg)
    a, h = gap * np.sin(xi), gap * np.cos(xi)
    bh = beta * h
    delta = a - bh
    e = np.exp(1j * sigma)
    v0 = -1.0                                      # tangency per unit alpha at k = 0

    def f_b(x):
        out = np.zeros(x.shape, complex)
        on = (x >= 0) & (x <= 1)
        out[on] = g_t(x[on] - bh) + v0 / beta
        up = x < 0
        if up.any():
            out[up] = f_b(x[up] + delta) / e
        return out

    def g_t(x):
        out = np.zeros(x.shape, complex)
        on = (x >= a) & (x <= a + 1)
        if on.any():
            out[on] = f_b(x[on] - bh) - e * v0 / beta
        up = x > a + 1
        if up.any():
            out[up] = e * g_t(x[up] - a - bh)
        return out

    x = (np.arange(n) + 0.5) / n
    p_upper = f_b(x) + g_t(x - bh)
    xt = x + a
    p_lower = (f_b(xt - bh) + g_t(xt)) / e
    dcp = 2 * (p_lower - p_upper)
    return np.mean(dcp * (x0 - x)), np.mean(dcp)
