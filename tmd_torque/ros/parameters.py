"""One declared parameter schema per node, and the one helper that declares and guards it.

Each node's parameters are written once, in ``tmd_torque/ros/params/<node>.yaml``, in the style
of generate_parameter_library (ros2_controllers): a tree whose leaves are parameters::

    <node>:
      ramp:
        rate_n_per_s:
          type: double                    # bool int double string, <type>_array,
                                          # double_or_double_array
          default_value: 2.0
          description: ramp rate (N/s)
          validation:
            bounds<>: RAMP_RATE_N_PER_S   # a tmd_torque.bounds.Bound, or [lo, hi]
          dynamic: true                   # mutability, below

Validation keys: ``bounds<>`` (scalars: the value; arrays: every element), given as the name
of a ``tmd_torque.bounds.Bound`` (the one table of physical bounds) or as ``[lo, hi]``;
``one_of<>`` (a list of choices, or ``"module:attribute"`` naming a table of the code: a
function's result, a list, a dict's keys); ``default_from: true`` makes ``default_value`` such a
reference too (the recorder's topics: the episode table; torque_predictor's network_runtime:
the one default runtime, a string); ``fixed_size<>``
(arrays); ``not_empty<>: true`` (strings and arrays). A leaf ``{shared: true}`` (plus an
optional mutability) takes the definition from ``params/shared.yaml`` (k_p, the camera pose,
the frame ids: config/shared.yaml sets them for every node); a managed node also gets
``params/managed.yaml`` (``autostart``).

Mutability (one of three per parameter, documented in the schema):

    read_only: true   fixed when the node starts (rclpy's read_only descriptor)
    dynamic: true     may change at any time, also while active: validated and applied live
    (neither)         managed (lifecycle) nodes only: writable while unconfigured or inactive
                      and read at the next configure (the pattern cleanup -> set parameters ->
                      configure); refused while active with the reason. A plain node has no
                      such state: its schema marks every parameter read_only or dynamic.

``NodeParameters(node, schema)`` declares every parameter with a ``ParameterDescriptor``
(description with the mutability, ``FloatingPointRange`` / ``IntegerRange`` from the bound,
``read_only``), checks the start values (a bad one raises ``ParameterError``: one line naming
the parameter, the value and what is allowed) and installs an on-set-parameters callback that
checks every later change the same way (and the lifecycle rule above). ``on_change(names)``
(optional) is called after a change was accepted, with the changed names, for the node to apply
its dynamic ones.
"""

from __future__ import annotations

import functools
import importlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from tmd_torque import bounds

#: where the schemas live
SCHEMA_DIR = Path(__file__).resolve().parent / "params"
SHARED_SCHEMA = "shared"
MANAGED_SCHEMA = "managed"

SCALAR_TYPES = ("bool", "int", "double", "string")
#: ``double_or_double_array``: one value for all, or one per element (impedance_setpoint's
#: k_p: one stiffness, or one per joint); declared with dynamic typing
EITHER = "double_or_double_array"
TYPES = SCALAR_TYPES + tuple(f"{t}_array" for t in SCALAR_TYPES) + (EITHER,)
READ_ONLY, CONFIGURE, DYNAMIC = "read_only", "configure", "dynamic"
_LEAF_KEYS = {"type", "default_value", "default_from", "description", "validation",
              "read_only", "dynamic"}
_VALIDATORS = {"bounds<>", "one_of<>", "fixed_size<>", "not_empty<>"}


#: parameters rclpy itself declares or reads
_RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")


class ParameterError(ValueError):
    """A parameter value the schema does not allow, or a schema that is malformed; the message
    is one line naming the parameter."""


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter (module docstring)."""

    name: str
    type: str
    default: Any
    description: str
    mutability: str
    lo: float | None = None
    hi: float | None = None
    #: the ``tmd_torque.bounds`` name of the range (None: a literal range or none)
    bound: str | None = None
    one_of: tuple | str | None = None
    fixed_size: int | None = None
    not_empty: bool = False

    @property
    def is_array(self) -> bool:
        return self.type.endswith("_array") and self.type != EITHER

    @property
    def element_type(self) -> str:
        if self.type == EITHER:
            return "double"
        return self.type[:-len("_array")] if self.is_array else self.type

    def choices(self) -> tuple | None:
        """The allowed values (``one_of<>``), the ``module:function`` form called now."""
        if isinstance(self.one_of, str):
            return tuple(resolve_reference(self.one_of))
        return self.one_of

    def check(self, value: Any) -> Any:
        """``value`` (converted: arrays as lists) if the schema allows it, else ParameterError."""
        sequence = self.is_array or (self.type == EITHER and not isinstance(value, float))
        elems = list(value) if sequence and hasattr(value, "__iter__") else [value]
        if sequence and isinstance(value, (str, bytes)):
            raise ParameterError(f"{self.name}: expected a {self.type}, got {value!r}")
        for v in elems:
            _check_type(self, v)
        if self.fixed_size is not None and len(elems) != self.fixed_size:
            raise ParameterError(f"{self.name}: needs {self.fixed_size} values, got {len(elems)}")
        if self.not_empty and (len(elems) == 0 if self.is_array else value == ""):
            raise ParameterError(f"{self.name}: must not be empty")
        if self.lo is not None:
            for v in elems:
                if not (math.isfinite(v) and self.lo <= v <= self.hi):
                    where = f" ({self.bound})" if self.bound else ""
                    raise ParameterError(f"{self.name}: {v!r} outside [{self.lo:g}, "
                                         f"{self.hi:g}]{where}")
        choices = self.choices()
        if choices is not None:
            for v in elems:
                if v not in choices:
                    raise ParameterError(f"{self.name}: {v!r} is not one of {list(choices)}")
        return elems if sequence else value

    def descriptor(self, managed: bool):
        """The rcl_interfaces ParameterDescriptor (ranges for scalars: rclpy applies them to
        scalars only; the helper checks array elements)."""
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

        what = {READ_ONLY: "read-only (fixed at start)",
                DYNAMIC: "dynamic (may change while active)",
                CONFIGURE: "set while unconfigured or inactive; read at configure"}
        text = self.description
        if self.lo is not None:
            text += f" [{self.lo:g}, {self.hi:g}]"
        choices = None if isinstance(self.one_of, str) else self.one_of
        if choices is not None:
            text += f"; one of {list(choices)}"
        d = ParameterDescriptor(description=f"{text}; {what[self.mutability]}",
                                read_only=self.mutability == READ_ONLY
                                or (self.mutability == CONFIGURE and not managed),
                                dynamic_typing=self.type == EITHER)
        if self.lo is not None and self.type == "double":
            d.floating_point_range = [FloatingPointRange(from_value=float(self.lo),
                                                         to_value=float(self.hi))]
        if self.lo is not None and self.type == "int":
            d.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi),
                                            step=1)]
        return d


def resolve_reference(ref: str):
    """``"module:attribute"`` -> the attribute (called if callable; a dict gives its keys, a
    scalar is itself: a scalar default, e.g. ``network.serving:DEFAULT_RUNTIME``)."""
    mod, _, attr = ref.partition(":")
    try:
        obj = getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError, ValueError) as err:
        raise ParameterError(f"cannot resolve {ref!r}: {err}") from None
    obj = obj() if callable(obj) else obj
    return obj if isinstance(obj, (str, bool, int, float)) else list(obj)


def _check_type(spec: ParamSpec, v: Any) -> None:
    t = spec.element_type
    ok = {"bool": isinstance(v, bool),
          "int": isinstance(v, int) and not isinstance(v, bool),
          "double": isinstance(v, float),
          "string": isinstance(v, str)}[t]
    if not ok:
        hint = " (write floats as 1.0, not 1)" if t == "double" and isinstance(v, int) else ""
        raise ParameterError(f"{spec.name}: expected {spec.type}, got {v!r}{hint}")


def _resolve_bound(name: str, where: str, value) -> tuple[float, float, str | None]:
    if isinstance(value, str):
        bound = getattr(bounds, value, None)
        if not isinstance(bound, bounds.Bound):
            raise ParameterError(f"{where}: bounds<> {value!r} is not a tmd_torque.bounds.Bound")
        return bound.lo, bound.hi, value
    if (isinstance(value, list) and len(value) == 2
            and all(isinstance(v, (int, float)) for v in value) and value[0] <= value[1]):
        return float(value[0]), float(value[1]), None
    raise ParameterError(f"{where}: bounds<> must be a Bound name or [lo, hi], got {value!r}")


def _leaf(name: str, leaf: dict, where: str, shared: dict[str, ParamSpec] | None) -> ParamSpec:
    if leaf.get("shared"):
        if shared is None or name not in shared:
            raise ParameterError(f"{where}: {name} is not a parameter of {SHARED_SCHEMA}.yaml")
        extra = set(leaf) - {"shared", "read_only", "dynamic", "type"}
        if extra:
            raise ParameterError(f"{where}: {name}: a shared parameter takes only its "
                                 f"mutability (and a double the type {EITHER}), not "
                                 f"{sorted(extra)}")
        base = shared[name]
        t = leaf.get("type", base.type)
        if t != base.type and not (base.type == "double" and t == EITHER):
            raise ParameterError(f"{where}: {name}: a shared {base.type} cannot become {t}")
        return ParamSpec(**{**base.__dict__, "type": t,
                            "mutability": _mutability(name, leaf, where)})
    unknown = set(leaf) - _LEAF_KEYS
    if unknown:
        raise ParameterError(f"{where}: {name}: unknown keys {sorted(unknown)}")
    t = leaf.get("type")
    if t not in TYPES:
        raise ParameterError(f"{where}: {name}: type {t!r} is not one of {list(TYPES)}")
    if "default_value" not in leaf or not leaf.get("description"):
        raise ParameterError(f"{where}: {name}: needs default_value and description")
    val = leaf.get("validation") or {}
    bad = set(val) - _VALIDATORS
    if bad:
        raise ParameterError(f"{where}: {name}: unknown validation {sorted(bad)}")
    lo = hi = bound = None
    if "bounds<>" in val:
        lo, hi, bound = _resolve_bound(name, where, val["bounds<>"])
    one_of = val.get("one_of<>")
    if one_of is not None and not isinstance(one_of, str):
        one_of = tuple(one_of)
    default = leaf["default_value"]
    if leaf.get("default_from"):  # the default is a table of the code ("module:attribute")
        default = resolve_reference(default)
    spec = ParamSpec(name=name, type=t, default=default,
                     description=str(leaf["description"]).strip(),
                     mutability=_mutability(name, leaf, where), lo=lo, hi=hi, bound=bound,
                     one_of=one_of, fixed_size=val.get("fixed_size<>"),
                     not_empty=bool(val.get("not_empty<>", False)))
    try:
        spec.check(spec.default)
    except ParameterError as err:
        raise ParameterError(f"{where}: the default of {err}") from None
    return spec


def _mutability(name: str, leaf: dict, where: str) -> str:
    if leaf.get("read_only") and leaf.get("dynamic"):
        raise ParameterError(f"{where}: {name} cannot be read_only and dynamic")
    return READ_ONLY if leaf.get("read_only") else DYNAMIC if leaf.get("dynamic") else CONFIGURE


def _walk(tree: dict, prefix: str, where: str, shared, out: dict) -> None:
    for key, sub in tree.items():
        name = f"{prefix}{key}"
        if not isinstance(sub, dict):
            raise ParameterError(f"{where}: {name}: expected a mapping")
        if "type" in sub or "shared" in sub:
            out[name] = _leaf(name, sub, where, shared)
        else:
            _walk(sub, f"{name}.", where, shared, out)


def _read(schema: str, shared) -> dict[str, ParamSpec]:
    path = SCHEMA_DIR / f"{schema}.yaml"
    if not path.is_file():
        raise ParameterError(f"no parameter schema {path}")
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict) or list(data) != [schema]:
        raise ParameterError(f"{path}: expected one top-level key {schema!r}")
    out: dict[str, ParamSpec] = {}
    _walk(data[schema] or {}, "", path.name, shared, out)
    return out


@functools.lru_cache(maxsize=None)
def load_schema(schema: str, managed: bool = False) -> dict[str, ParamSpec]:
    """Name -> ParamSpec of node ``schema`` (``params/<schema>.yaml``, with its shared entries
    resolved; ``managed``: ``params/managed.yaml`` first)."""
    shared = _read(SHARED_SCHEMA, None)
    own = _read(schema, shared)
    if not managed:
        return own
    common = _read(MANAGED_SCHEMA, None)
    clash = set(common) & set(own)
    if clash:
        raise ParameterError(f"{schema}.yaml repeats the managed parameters {sorted(clash)}")
    return {**common, **own}


def schema_names() -> list[str]:
    """Every node schema in ``params/`` (not shared.yaml and managed.yaml)."""
    return sorted(p.stem for p in SCHEMA_DIR.glob("*.yaml")
                  if p.stem not in (SHARED_SCHEMA, MANAGED_SCHEMA))


class NodeParameters:
    """The parameters of ``node`` from its schema (module docstring)."""

    def __init__(self, node, schema: str, on_change=None) -> None:
        from rclpy.exceptions import (
            InvalidParameterTypeException,
            InvalidParameterValueException,
        )

        from tmd_torque.ros.lifecycle import ManagedNode

        self.node, self.schema = node, schema
        self.managed = isinstance(node, ManagedNode)
        self.specs = load_schema(schema, self.managed)
        self.on_change = on_change
        for name, spec in self.specs.items():
            try:
                node.declare_parameter(name, spec.default, spec.descriptor(self.managed))
            except InvalidParameterTypeException as err:
                hint = " (write floats as 1.0, not 1)" if spec.element_type == "double" else ""
                raise ParameterError(f"{schema}: {name}: expected {spec.type}{hint}: "
                                     f"{_one_line(err)}") from None
            except InvalidParameterValueException as err:
                raise ParameterError(f"{schema}: {_one_line(err)}") from None
            try:
                spec.check(node.get_parameter(name).value)
            except ParameterError as err:
                raise ParameterError(f"{schema}: {err}") from None
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._on_post_set)
        unknown = self.unknown_overrides()
        if unknown:  # a typo in a config file would otherwise go unnoticed (rclpy ignores it)
            node.get_logger().warning(
                f"ignoring parameters {schema} does not declare: {unknown} (its schema: "
                f"tmd_torque/ros/params/{schema}.yaml)")

    def unknown_overrides(self) -> list[str]:
        """Overrides given to the node (parameter files, ``-p``) that neither its schema nor
        the shared one declares (the shared ones reach every node through ``/**``)."""
        known = set(self.specs) | set(load_schema(SHARED_SCHEMA)) | set(_RCLPY_PARAMETERS)
        return sorted(n for n in getattr(self.node, "_parameter_overrides", {})
                      if n not in known and not n.startswith("qos_overrides."))

    def __getitem__(self, name: str) -> Any:
        value = self.node.get_parameter(name).value
        return list(value) if self.specs[name].is_array or (
            self.specs[name].type == EITHER and not isinstance(value, float)) else value

    def _on_set(self, params):
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            spec = self.specs.get(p.name)
            if spec is None:
                continue  # not ours (use_sim_time, ...): rclpy's own rules
            reason = self.refusal(spec, p.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def refusal(self, spec: ParamSpec, value) -> str | None:
        """Why setting ``spec`` to ``value`` now is refused (None: accepted)."""
        if spec.mutability == CONFIGURE and self.managed:
            state = self.node.lifecycle_state
            if state not in ("unconfigured", "inactive"):
                return (f"{spec.name} is read at configure: not while {state} (deactivate "
                        f"{self.node.get_name()}, cleanup, set it, configure)")
        try:
            spec.check(value)
        except ParameterError as err:
            return str(err)
        return None

    def _on_post_set(self, params) -> None:
        names = [p.name for p in params if p.name in self.specs]
        later = [n for n in names if self.specs[n].mutability == CONFIGURE]
        if later and self.managed and self.node.lifecycle_state == "inactive":
            self.node.get_logger().info(
                f"{', '.join(later)} set: read at the next configure (cleanup, then configure)")
        if names and self.on_change is not None:
            self.on_change(names)


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())
