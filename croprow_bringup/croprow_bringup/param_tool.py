"""``croprow param list | get | set`` over a node's parameter services (our ``ros2 param``), and
``croprow arm | disarm`` over the controller's ~/enable service."""
from __future__ import annotations

import sys
import time

import yaml
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from std_srvs.srv import SetBool

from croprow_msgs_py.errors import ConfigError, GraphError, RefusedError
from croprow_msgs_py.probe import Probe

_FIELDS = {ParameterType.PARAMETER_BOOL: "bool_value", ParameterType.PARAMETER_INTEGER: "integer_value",
           ParameterType.PARAMETER_DOUBLE: "double_value", ParameterType.PARAMETER_STRING: "string_value"}


def _call(probe: Probe, srv_type, name: str, request, timeout: float):
    client = probe.node.create_client(srv_type, name)
    if not client.wait_for_service(timeout_sec=timeout):
        raise GraphError(f"{name} is not available: is the node running (croprow topic list shows the graph)?")
    future = client.call_async(request)
    end = time.monotonic() + timeout
    while not future.done() and time.monotonic() < end:
        time.sleep(0.01)
    if not future.done():
        raise GraphError(f"{name} did not answer within {timeout:.0f} s")
    return future.result()


def _node(name: str) -> str:
    return name if name.startswith("/") else f"/{name}"


def value_of(v: ParameterValue):
    field = _FIELDS.get(v.type)
    if field is None:
        return None if v.type == ParameterType.PARAMETER_NOT_SET else "<array>"
    return getattr(v, field)


def typed_value(current: ParameterValue, text: str, name: str) -> ParameterValue:
    """``text`` (YAML, as ros2 param set takes it) as a value of the parameter's current type."""
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError:
        raw = text
    kind = current.type
    if kind == ParameterType.PARAMETER_DOUBLE and isinstance(raw, int) and not isinstance(raw, bool):
        raw = float(raw)  # 2 for a double parameter means 2.0
    if kind == ParameterType.PARAMETER_STRING:
        raw = text
    ok = {ParameterType.PARAMETER_BOOL: isinstance(raw, bool),
          ParameterType.PARAMETER_INTEGER: isinstance(raw, int) and not isinstance(raw, bool),
          ParameterType.PARAMETER_DOUBLE: isinstance(raw, float),
          ParameterType.PARAMETER_STRING: True}.get(kind, False)
    if not ok:
        raise ConfigError(f"{name}: {text!r} is not a {_FIELDS.get(kind, 'settable value').split('_')[0]}")
    value = ParameterValue(type=kind)
    setattr(value, _FIELDS[kind], raw)
    return value


def param_list(node: str, timeout: float = 10.0, out=sys.stdout) -> list[str]:
    with Probe("croprow_param") as probe:
        names = sorted(_call(probe, ListParameters, f"{_node(node)}/list_parameters", ListParameters.Request(),
                             timeout).result.names)
        values = _call(probe, GetParameters, f"{_node(node)}/get_parameters", GetParameters.Request(names=names),
                       timeout).values
    for n, v in zip(names, values):
        out.write(f"{n}: {value_of(v)}\n")
    return names


def param_get(node: str, name: str, timeout: float = 10.0):
    with Probe("croprow_param") as probe:
        v = _call(probe, GetParameters, f"{_node(node)}/get_parameters", GetParameters.Request(names=[name]),
                  timeout).values[0]
    if v.type == ParameterType.PARAMETER_NOT_SET:
        raise ConfigError(f"{_node(node)} has no parameter {name}")
    return value_of(v)


def param_set(node: str, name: str, text: str, timeout: float = 10.0) -> None:
    """Set one parameter; ConfigError with the node's reason when it refuses."""
    with Probe("croprow_param") as probe:
        current = _call(probe, GetParameters, f"{_node(node)}/get_parameters", GetParameters.Request(names=[name]),
                        timeout).values[0]
        if current.type == ParameterType.PARAMETER_NOT_SET:
            raise ConfigError(f"{_node(node)} has no parameter {name}")
        value = typed_value(current, text, name)
        result = _call(probe, SetParameters, f"{_node(node)}/set_parameters",
                       SetParameters.Request(parameters=[Parameter(name=name, value=value)]), timeout).results[0]
    if not result.successful:
        raise ConfigError(f"{_node(node)} refused {name} = {text}: {result.reason}")


def set_armed(node: str, armed: bool, timeout: float = 10.0) -> str:
    """Call ``NODE/enable`` (std_srvs/SetBool); returns the node's answer, RefusedError when it says no."""
    with Probe("croprow_arm") as probe:
        answer = _call(probe, SetBool, f"{_node(node)}/enable", SetBool.Request(data=armed), timeout)
    if not answer.success:
        raise RefusedError(f"{_node(node)} did not {'arm' if armed else 'disarm'}: {answer.message}")
    return answer.message
