"""Which inference runtime serves the torque network: the one default of every face.

The simulation's torque sources (``tmd_torque.torques.network``, ``sim evaluate``), the
``network predict`` CLI and the torque_predictor node (its parameter ``network_runtime``,
whose schema default is ``DEFAULT_RUNTIME`` by reference) all build
``runtime.NetworkPredictor`` with ``DEFAULT_RUNTIME`` unless told otherwise, so that the
simulation evaluates the runtime the node serves.

``DEFAULT_RUNTIME`` is chosen by the node-path latency bench (``bench/bench_network.py
--node-path``: a new grid = encoder + the grid's contact field + one step, and a step on the
cached grid, p50 / p99 after the warm-up, the first calls of a fresh process, and the torques'
agreement with eager torch; docs/BENCHMARKS.md has the numbers): onnxruntime, whose first
inference in a fresh process costs a tenth to a half of OpenVINO's, whose new-grid p50 and p99
were below OpenVINO's in three of four loaded runs (quiet: 1.75 / 1.99 ms against 1.86 / 2.43
for the full pass), whose torques agree with eager torch within 3e-7 N m, and which the
simulation's evaluations were run with. The per-step head is ``runtime.SplitHead``
(numpy and ``head_kernels``) for every runtime, so the runtime sets the new-grid cost only.

No torch import here: the CLI's parser and the parameter schema read these names.
"""

from __future__ import annotations

#: the runtimes ``runtime.make_runtime`` builds (``runtime`` module docstring)
RUNTIMES = ("torch", "torch_traced", "onnxruntime", "openvino")
#: the runtime every face serves by default (module docstring: why this one)
DEFAULT_RUNTIME = "onnxruntime"
#: warm-up rounds of a ``runtime.NetworkPredictor`` as it is built (each: a new grid, then a
#: step on it; ``NetworkPredictor.warm_up``); torque_predictor's ``network_warm_up_rounds``
WARM_UP_ROUNDS = 10


def check_runtime(name) -> str:
    """``name`` if it is one of ``RUNTIMES``, else ValueError (one line naming the choices)."""
    if name not in RUNTIMES:
        raise ValueError(f"network runtime must be one of {', '.join(RUNTIMES)}, got {name!r}")
    return name
