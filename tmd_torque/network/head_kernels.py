"""Compiled part of the per-step head (``runtime.SplitHead``): a matrix-vector product that reads
only the weights of the input's nonzero entries.

    out <- out + W v = out + sum_{k: v_k != 0} v_k W[:, k]        (W (m, n), v (n,))

with W stored transposed (``WT`` = W^T, (n, m), row k = column k of W, contiguous), so that
each nonzero v_k adds one contiguous row. The head's inputs are sparse: after a ReLU about
half of a hidden layer is zero, and the contact features phi are zero (or, for the distances
d_i, one) at every point and link away from the object (``contact_features``). The step is
memory-bound (its weights, ~8 MB, do not stay in a core's cache between control steps), so
reading only the rows of the nonzero entries is what makes it faster, not the arithmetic.

Same sums as the dense product in another order: equal up to float32 rounding (the tests
compare with the dense numpy head and with the model in torch). numba as in
``contact_kernels`` (same on-disk cache location).
"""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache",
                                                      "tmd_torque", "numba"))

import numba  # noqa: E402


@numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def accumulate_rows(wt, v, out):  # pragma: no cover - compiled
    """out += wt.T @ v over the nonzero entries of v only (module docstring); wt (n, m)
    float32 C-contiguous, v (n,) float32, out (m,) float32, in place."""
    m = out.shape[0]
    for k in range(v.shape[0]):
        s = v[k]
        if s != 0.0:
            for j in range(m):
                out[j] += s * wt[k, j]


def affine_sparse(wt: np.ndarray, b: np.ndarray, h: np.ndarray) -> np.ndarray:
    """W h + b (float32) for an input h with many zeros (a ReLU's output), W given as
    ``wt`` = W^T."""
    out = b.copy()
    accumulate_rows(wt, np.ascontiguousarray(h, np.float32), out)
    return out


def warm_up() -> None:
    """Compile (or load from the cache) for the float32 signature, here rather than in the first
    control step."""
    out = np.zeros(2, np.float32)
    accumulate_rows(np.ones((3, 2), np.float32), np.array([1.0, 0.0, 2.0], np.float32), out)
