"""ONE registry of torque predictors, ONE naming scheme, both faces per name.

Names use underscores (the ROS parameter style):

============================  ==============================================================
``baseline_constant``         paper Sec. V-A: tau_bc = (0, 1.6, 0.8) N m per finger
``baseline_scaled``           paper Sec. V-A: tau_bs = (F_g / 10 N) tau_bc
``zero``                      tau = 0 (the fingers only keep their closed positions; tests)
``optimizer``                 Sec. III optimizer (``tmd_torque.torques.optimizer``)
``network``                   Sec. IV network on the exact SDF (``tmd_torque.torques.network``)
``network_observed``          the same network; in the simulation on the completed single view
``network_x<s>``              simulation only: ``network`` with its output scale set to s
``network_observed_x<s>``     (e.g. ``network_x1.15``), to choose the scale by simulated outcome
``network_err<a>``            simulation only, a what-if: optimizer + a (network - optimizer)
============================  ==============================================================

Each entry gives both faces:

- the node's ``Predictor`` (``make_predictor(name, **options)``; ``PredictionInput -> tau``);
- the simulation's torque source (``get_torque_source(name)``; ``source(closed, F_g) -> tau``),
  built by the one adapter ``tmd_torque.torques.adapter.PredictorSource`` from the entry's
  predictor (``sdf`` says where its grid comes from), or by the entry's explicit ``source``
  factory: the built-in ones are ``PredictorSource`` subclasses (``OptimizerTorques`` adds the
  ``contacts="mujoco"`` option that needs the simulator state; ``NetworkTorques`` reports its
  compute time).

In the node the grid is whatever ``sdf_grid`` carries, so ``network_observed`` predicts like
``network`` there (its name says which observation it was evaluated on).

**Old spellings.** ``baseline-constant``, ``baseline-scaled`` and ``network-observed`` (and any
name with hyphens for underscores) are accepted as *input* by ``make_predictor``,
``get_torque_source``, ``register*`` and the command line, normalised by ``canonical_name``.
The evaluation's results files (``tmd_torque.sim.evaluate``) keep their method keys:
``results_key(name)`` is the hyphenated spelling for the three names that had one, so that
files written before and after this change stay resumable (the resume compares the keys).

Factories may be lazy ``"module:attribute"`` strings, imported on first use: importing this
registry imports neither torch, Pinocchio nor clarabel.
"""

from __future__ import annotations

import importlib
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, replace

from tmd_torque.torques.adapter import SDF_MODES, PredictorSource
from tmd_torque.torques.protocol import Predictor, TorqueSource

_Lazy = Callable | str

#: Results-file method keys of names that were hyphenated before the single registry.
RESULTS_KEYS = {"baseline_constant": "baseline-constant", "baseline_scaled": "baseline-scaled",
                "network_observed": "network-observed"}


@dataclass(frozen=True)
class Entry:
    """One registered name: ``predictor(**options) -> Predictor`` (node face; None: source
    only), ``source() -> TorqueSource`` (simulation face; None: ``PredictorSource`` of
    ``predictor()`` with ``sdf``)."""

    name: str
    predictor: _Lazy | None = None
    source: _Lazy | None = None
    sdf: str | None = None


def canonical_name(name: str) -> str:
    """The registry's spelling of ``name``: hyphens become underscores (old spellings such as
    ``baseline-scaled`` are accepted as input only)."""
    if not isinstance(name, str) or not name or name.strip() != name:
        raise ValueError(f"torque source name must be a non-empty string, got {name!r}")
    return name.replace("-", "_")


def results_key(name: str) -> str:
    """The evaluation results' method key of ``name`` (module docstring)."""
    c = canonical_name(name)
    return RESULTS_KEYS.get(c, c)


def _check_factory(factory) -> None:
    if isinstance(factory, str):
        if factory.count(":") != 1 or not all(factory.split(":")):
            raise ValueError(f"lazy factory must be 'module:attribute', got {factory!r}")
    elif not callable(factory):
        raise ValueError(f"factory must be callable or 'module:attribute', got {factory!r}")


def _resolve(name: str, factory):
    if not isinstance(factory, str):
        return factory
    mod_name, attr = factory.split(":")
    try:
        return getattr(importlib.import_module(mod_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"torque source {name!r}: cannot load {factory!r}: {exc}") from exc


_REGISTRY: dict[str, Entry] = {}


def register(name: str, predictor: _Lazy | None = None, *, source: _Lazy | None = None,
             sdf: str | None = None, overwrite: bool = False) -> None:
    """Register ``name`` (canonicalised) with its predictor factory and/or source factory."""
    name = canonical_name(name)
    if predictor is None and source is None:
        raise ValueError(f"{name!r}: give a predictor factory, a source factory or both")
    for f in (predictor, source):
        if f is not None:
            _check_factory(f)
    if sdf not in SDF_MODES:
        raise ValueError(f"sdf must be one of {SDF_MODES}, got {sdf!r}")
    if name in _REGISTRY and not overwrite:
        raise ValueError(f"torque source {name!r} is already registered")
    _REGISTRY[name] = Entry(name, predictor, source, sdf)


def register_torque_source(name: str, factory: _Lazy, *, overwrite: bool = False) -> None:
    """Register a simulation-only source: ``factory() -> source`` or ``"module:attribute"``."""
    register(name, source=factory, overwrite=overwrite)


#: ``network_x<s>`` / ``network_observed_x<s>``: the network with its output scale set to s
#: (simulation-only; the calibration by simulated outcome, ``network calibrate --from-eval``)
SCALED_NETWORK = re.compile(r"^(network|network_observed)_x([0-9]+(?:\.[0-9]+)?)$")


def scaled_network_name(name: str, scale: float) -> str:
    """The source name of network ``name`` (``network`` or ``network_observed``) at ``scale``."""
    return f"{canonical_name(name)}_x{scale:.2f}"


def _scaled_network_entry(name: str) -> Entry | None:
    m = SCALED_NETWORK.match(name)
    if m is None:
        return None
    scale = float(m.group(2))  # range-checked by NetworkTorques before the weights load
    observed = m.group(1) == "network_observed"

    def factory():
        from tmd_torque.torques.network import NetworkTorques

        return NetworkTorques(observed=observed, output_scale=scale, name=name)
    return Entry(name, source=factory)


#: ``network_err<a>``: the optimizer's torques plus a times the network's error (what-if)
ERROR_SCALED_NETWORK = re.compile(r"^network_err([0-9]+(?:\.[0-9]+)?)$")


def _error_scaled_entry(name: str) -> Entry | None:
    m = ERROR_SCALED_NETWORK.match(name)
    if m is None:
        return None
    factor = float(m.group(1))  # range-checked by NetworkErrorScaled

    def factory():
        from tmd_torque.torques.network import NetworkErrorScaled

        return NetworkErrorScaled(factor, name=name)
    return Entry(name, source=factory)


#: ``optimizer_gap_w<mm>``, ``optimizer_gap_k<k>``, ``optimizer_gap_w<mm>_k<k>``: the continuous
#: contact model with a gap window of <mm> mm and / or the contact stiffness k (N/m); a suffix
#: ``_kp``: its torques commanded through the joint impedance (``OptimizerKpTorques``, Eq. 2a
#: of ``optimizer.model``, k_p of the evaluation's ``SimSettings``)
_NUM = r"([0-9]+(?:\.[0-9]+)?)"
GAP_OPTIMIZER = re.compile(rf"^optimizer_gap(?:_w{_NUM})?(?:_k{_NUM})?(_kp)?$")
#: ``optimizer_gap[_w<mm>][_k<k>]_dq<deg>[_dv<mm>][_dw<deg>]`` (at least one of dq, dv, dw):
#: the continuous contact model with the box (3b) of ``optimizer.model`` on the plan's
#: displacements, |dq_j| <= <deg> deg, |dv| <= <mm> mm and |dw| <= <deg> deg per axis
GAP_BOUNDED_OPTIMIZER = re.compile(
    rf"^optimizer_gap(?:_w{_NUM})?(?:_k{_NUM})?(?:_dq{_NUM})?(?:_dv{_NUM})?(?:_dw{_NUM})?$")


def _gap_bounded_entry(name: str) -> Entry | None:
    m = GAP_BOUNDED_OPTIMIZER.match(name)
    if m is None or all(m.group(i) is None for i in (3, 4, 5)):
        return None
    window = None if m.group(1) is None else 1e-3 * float(m.group(1))
    k = None if m.group(2) is None else float(m.group(2))
    dq, dv, dw = (None if m.group(i) is None else float(m.group(i)) for i in (3, 4, 5))

    def factory():
        from tmd_torque.optimizer.model import DisplacementBounds
        from tmd_torque.torques.optimizer import OptimizerGapTorques

        bounds = DisplacementBounds(None if dq is None else math.radians(dq),
                                    None if dv is None else 1e-3 * dv,
                                    None if dw is None else math.radians(dw))
        return OptimizerGapTorques(gap_window_m=window, k_n_per_m=k,
                                   displacement_bounds=bounds)
    return Entry(name, source=factory)


def _gap_stiffness_entry(name: str) -> Entry | None:
    bounded = _gap_bounded_entry(name)
    if bounded is not None:
        return bounded
    m = GAP_OPTIMIZER.match(name)
    if m is None or (m.group(1) is None and m.group(2) is None and m.group(3) is None):
        return None
    window = None if m.group(1) is None else 1e-3 * float(m.group(1))
    k = None if m.group(2) is None else float(m.group(2))
    with_kp = m.group(3) is not None

    def factory():
        from tmd_torque.grasps.contacts import DEFAULT_GAP_WINDOW_M
        from tmd_torque.torques.optimizer import OptimizerGapTorques, OptimizerKpTorques

        if with_kp:
            return OptimizerKpTorques(gap_window_m=DEFAULT_GAP_WINDOW_M if window is None
                                      else window, k_n_per_m=k)
        return OptimizerGapTorques(gap_window_m=window, k_n_per_m=k)
    return Entry(name, source=factory)


def _entry(name: str, what: str) -> Entry:
    try:
        c = canonical_name(name)
    except ValueError:
        c = name
    if c not in _REGISTRY and what == "torque source":
        scaled = (_scaled_network_entry(c) or _error_scaled_entry(c)
                  or _gap_stiffness_entry(c))
        if scaled is not None:
            return scaled
    if c not in _REGISTRY:
        names = available() if what == "predictor" else list(torque_source_names())
        raise ValueError(f"unknown {what} {name!r}; "
                         f"{'available' if what == 'predictor' else 'known'}: {names}")
    return _REGISTRY[c]


def available() -> list[str]:
    """Names with a node face (``make_predictor``)."""
    return sorted(n for n, e in _REGISTRY.items() if e.predictor is not None)


def torque_source_names() -> tuple[str, ...]:
    """Names with a simulation face (``get_torque_source``): every registered name."""
    return tuple(sorted(_REGISTRY))


def make_predictor(name: str, **options) -> Predictor:
    """The node's predictor ``name`` (old spellings accepted) built with ``options``."""
    e = _entry(name, "predictor")
    if e.predictor is None:
        raise ValueError(f"{e.name!r} is a simulation-only torque source; predictors: "
                         f"{available()}")
    factory = _resolve(e.name, e.predictor)
    try:
        pred = factory(**options)
    except TypeError as err:
        raise ValueError(f"predictor {e.name!r} does not take the options {options}: {err}") \
            from err
    return pred if pred.name == e.name else replace(pred, name=e.name)


def get_torque_source(name: str) -> TorqueSource:
    """A new instance of the simulation's torque source ``name`` (old spellings accepted)."""
    e = _entry(name, "torque source")
    if e.source is not None:
        source = _resolve(e.name, e.source)()
    else:
        source = PredictorSource(make_predictor(e.name), sdf=e.sdf)
    if not callable(source):
        raise ValueError(f"torque source {e.name!r}: factory returned a non-callable {source!r}")
    return source


def _optimizer_factory(**options) -> Predictor:
    """The Sec. III optimizer on a known object: needs ``object_spec`` and the hand pose
    (imported lazily: it pulls in Pinocchio and clarabel)."""
    from tmd_torque.torques.optimizer import optimizer_predictor

    return optimizer_predictor(**options)


def _network_factory(**options) -> Predictor:
    """The torque network (Sec. IV) from shipped or given weights (``weights``: base path;
    ``runtime``: ``tmd_torque.network.serving.RUNTIMES``, default ``DEFAULT_RUNTIME``); imported
    lazily (torch and the runtime)."""
    from tmd_torque.torques.network import network_predictor

    return network_predictor(**options)


_A = "tmd_torque.torques.adapter"
register("baseline_constant", f"{_A}:baseline_constant_predictor",
         source=f"{_A}:BaselineConstant")
register("baseline_scaled", f"{_A}:baseline_scaled_predictor", source=f"{_A}:BaselineScaled")
register("zero", f"{_A}:zero_predictor", source=f"{_A}:ZeroTorques")
register("optimizer", _optimizer_factory, source="tmd_torque.torques.optimizer:OptimizerTorques")
#: the continuous contact model (every point within 3 mm with its gap), for comparisons
register_torque_source("optimizer_gap", "tmd_torque.torques.optimizer:OptimizerGapTorques")
#: the continuous contact model with the box (3b) on the plan's displacements
#: (``torques.optimizer.DEFAULT_DISPLACEMENT_BOUNDS``), for comparisons
register_torque_source("optimizer_gap_bounded",
                       "tmd_torque.torques.optimizer:OptimizerGapBoundedTorques")
#: the threshold model's torques commanded through the joint impedance (Eq. 2a of
#: ``optimizer.model``, k_p of the evaluation's ``SimSettings``), for comparisons
register_torque_source("optimizer_kp", "tmd_torque.torques.optimizer:OptimizerKpTorques")
register("network", _network_factory, source="tmd_torque.torques.network:NetworkTorques",
         sdf="exact")
register("network_observed", _network_factory,
         source="tmd_torque.torques.network:network_observed_source", sdf="observed")
