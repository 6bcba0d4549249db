"""Torque sources for the simulated protocol (paper Sec. V-A): tau = source(closed grasp, F_g).

A torque source is any callable

    source(closed: ClosedGrasp, f_g_n: float) -> tau_nm, shape (12,), ACTUATED_JOINT_NAMES order,

called once per run after the fingers closed (``tmd_torque.sim.protocol``). ``closed`` carries
the input grasp, the object, the measured ``q_closed_rad`` and MuJoCo's contacts in the hand
frame; ``closed.grasp_closed()`` is the grasp with q replaced by q_closed (and the actual hand
pose), the input the optimizer of Sec. III and the network of Sec. IV expect.

Built-in sources (the paper's baselines, Sec. V-A, ``tmd_torque.control.baselines``):

- ``baseline-constant``: tau_bc = (0, 1.6, 0.8) N m per finger, independent of F_g;
- ``baseline-scaled``: tau_bs = (F_g / 10 N) tau_bc;
- ``zero``: tau = 0 (the fingers only keep their closed positions; for tests);
- ``optimizer``: the Sec. III optimizer on the closed grasp (``tmd_torque.optimizer.sim_source``,
  registered lazily, imported on first use); it raises a ``ValueError`` when infeasible;
- ``network`` / ``network-observed``: the torque network of Sec. IV on the exact / the completed
  single-view SDF (``tmd_torque.network.sources``, lazily; needs the shipped weights).

Other subsystems add theirs by name with ``register_torque_source(name, factory)``, where
``factory`` is a zero-argument callable returning a source, or a lazy ``"module:attribute"``
string resolved (imported) on first use, so that e.g. the CLI can offer ``--torques optimizer``
without importing the optimizer up front.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Protocol

import numpy as np

from tmd_torque.control.baselines import baseline_constant_nm, baseline_scaled_nm
from tmd_torque.hand.description import N_ACTUATED
from tmd_torque.sim.protocol import ClosedGrasp, check_torques


class TorqueSource(Protocol):
    def __call__(self, closed: ClosedGrasp, f_g_n: float) -> np.ndarray: ...


class BaselineConstant:
    """tau_bc: 1.6 N m at each j1, 0.8 N m at each coupled j2, 0 at j0 (Sec. V-A)."""

    name = "baseline-constant"

    def __call__(self, closed: ClosedGrasp, f_g_n: float) -> np.ndarray:
        return baseline_constant_nm()


class BaselineScaled:
    """tau_bs = (F_g / 10 N) tau_bc (Sec. V-A)."""

    name = "baseline-scaled"

    def __call__(self, closed: ClosedGrasp, f_g_n: float) -> np.ndarray:
        return baseline_scaled_nm(f_g_n)


class ZeroTorques:
    """tau = 0: the impedance set-point equals the measured closed q (Eq. 8 with tau = 0)."""

    name = "zero"

    def __call__(self, closed: ClosedGrasp, f_g_n: float) -> np.ndarray:
        return np.zeros(N_ACTUATED)


class FixedTorques:
    """A fixed torque vector (12,), N m, whatever the grasp and F_g (e.g. stored predictions)."""

    name = "fixed"

    def __init__(self, tau_nm):
        self.tau_nm = check_torques(tau_nm)

    def __call__(self, closed: ClosedGrasp, f_g_n: float) -> np.ndarray:
        return self.tau_nm.copy()


_Factory = Callable[[], TorqueSource] | str
_REGISTRY: dict[str, _Factory] = {
    BaselineConstant.name: BaselineConstant,
    BaselineScaled.name: BaselineScaled,
    ZeroTorques.name: ZeroTorques,
    "optimizer": "tmd_torque.optimizer.sim_source:OptimizerTorques",
    "network": "tmd_torque.network.sources:NetworkTorques",
    "network-observed": "tmd_torque.network.sources:network_observed_source",
}


def register_torque_source(name: str, factory: _Factory, *, overwrite: bool = False) -> None:
    """Register a torque source factory under ``name`` (see the module docstring)."""
    if not isinstance(name, str) or not name or name.strip() != name:
        raise ValueError(f"torque source name must be a non-empty string, got {name!r}")
    if isinstance(factory, str):
        if factory.count(":") != 1 or not all(factory.split(":")):
            raise ValueError(f"lazy factory must be 'module:attribute', got {factory!r}")
    elif not callable(factory):
        raise ValueError(f"factory must be callable or 'module:attribute', got {factory!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"torque source {name!r} is already registered")
    _REGISTRY[name] = factory


def torque_source_names() -> tuple[str, ...]:
    """Names of the registered torque sources."""
    return tuple(sorted(_REGISTRY))


def get_torque_source(name: str) -> TorqueSource:
    """A new instance of the torque source registered as ``name``."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown torque source {name!r}; known: {list(torque_source_names())}")
    factory = _REGISTRY[name]
    if isinstance(factory, str):
        mod_name, attr = factory.split(":")
        try:
            factory = getattr(importlib.import_module(mod_name), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"torque source {name!r}: cannot load {_REGISTRY[name]!r}: {exc}") \
                from exc
    source = factory()
    if not callable(source):
        raise ValueError(f"torque source {name!r}: factory returned a non-callable {source!r}")
    return source
