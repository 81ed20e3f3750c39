"""Writes the MAT-file fixtures with SciPy, an independent writer.

Run with SciPy installed (`python make.py`); the expected values in
`stages/src/formats/mat.rs` are the ones below.
"""
import numpy as np
from scipy.io import savemat

n = 6
t = np.arange(n) / 2048.0
force = np.array([[0.0, 10.5, 3.25, -0.5, 0.0, 0.125]]).T * np.array([1.0, 2.0, -1.0])
accel = np.arange(n * 3, dtype=float).reshape(3, n).T - 4.0
variables = {
    "time_s": t.reshape(n, 1),
    "force_N": force,
    "accel_m_s2": accel,
    "freq_hz": np.array([[10.0, 20.0, 40.0]]),
    "frf": np.array([[1 + 2j, -0.5 + 0.25j, 3e-3 - 1e-4j]]),
    "counts": np.array([[-3, 7], [300, -32768]], dtype=np.int16),
    "clipped": np.array([[True, False, True]]),
    "point": "p3 \u00b0",
    "settings": {"fs": 2048.0},
    "notes": np.array(["a", "bc"], dtype=object),
}
savemat("scipy_v5.mat", variables, do_compression=False)
savemat("scipy_v7_compressed.mat", variables, do_compression=True)
