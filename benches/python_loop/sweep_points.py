"""The Python loop a lab would write instead of a `pipeline sweep` (issue 40).

For each gamma: the paper's static gain from the modal model the pipeline
published (results/model/*.npy), its closed loop's true H-infinity norm by
SLICOT's AB13DD (python-control), and through the sensor chain of the
shipped config its stability (eigenvalues) and gain margin (bisection on
the gain's scale, 40 steps). Prints the points per second.

Usage: python sweep_points.py RESULTS_DIR POINTS
"""

import sys
import time

import control
import numpy as np


def static_gain(b0, d, gamma):
    """G = V diag(max(1/gamma - 1/lambda, 0)) V^T, with V, lambda of B0^T D^-1 B0."""
    s = b0.T @ (b0 / d[:, None])
    lam, v = np.linalg.eigh(s)
    return (v * np.maximum(1.0 / gamma - 1.0 / lam, 0.0)) @ v.T


def plant(b0, d, k):
    """x = (q, q'), u at the actuators, y = B0^T q' (the velocity)."""
    n, p = b0.shape
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-np.diag(k), -np.diag(d)]])
    b = np.vstack([np.zeros((n, p)), b0])
    c = np.hstack([np.zeros((p, n)), b0.T])
    return control.ss(a, b, c, np.zeros((p, p)))


def chain_lag():
    """The shipped chain over its ideal differentiator: the corner at 16 kHz
    and a 4th-order Butterworth at 5 kHz (configs/default.toml)."""
    corner = 2 * np.pi * 16000.0
    wc = 2 * np.pi * 5000.0
    poles = [wc * np.exp(1j * np.pi * (2 * k + 4 - 1) / 8) for k in range(1, 5)]
    den = np.real(np.poly(poles))
    lag = control.tf([1.0], [1.0 / corner, 1.0]) * control.tf([wc**4], den)
    return control.ss(lag)


def unstable(sys_, g, lag, scale):
    loop = control.feedback(sys_, control.append(*([lag] * g.shape[0])) * (scale * g))
    return np.max(np.real(np.linalg.eigvals(loop.A))) > 0.0


def point(b0, d, k, open_loop, lag, gamma):
    g = static_gain(b0, d, gamma)
    closed = control.feedback(open_loop, control.ss([], [], [], g))
    norm = control.norm(closed, p="inf")
    stable = not unstable(open_loop, g, lag, 1.0)
    margin = None
    if stable:
        lo, hi = 1.0, 1000.0
        if unstable(open_loop, g, lag, hi):
            for _ in range(40):
                mid = np.sqrt(lo * hi)
                if unstable(open_loop, g, lag, mid):
                    hi = mid
                else:
                    lo = mid
            margin = lo
    return norm, stable, margin


def main():
    results, points = sys.argv[1], int(sys.argv[2])
    b0 = np.load(f"{results}/model/B0.npy")
    d = np.load(f"{results}/model/D_diag.npy").ravel()
    k = np.load(f"{results}/model/K_diag.npy").ravel()
    open_loop, lag = plant(b0, d, k), chain_lag()
    gammas = np.geomspace(0.3, 30.0, points)
    started = time.perf_counter()
    for gamma in gammas:
        point(b0, d, k, open_loop, lag, gamma)
    elapsed = time.perf_counter() - started
    print(f"python-control {control.__version__}: {points} points in {elapsed:.2f} s: "
          f"{points / elapsed:.1f} points/s")


if __name__ == "__main__":
    main()
