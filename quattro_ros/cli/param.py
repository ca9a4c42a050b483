"""``quattro param``: list, get, set and describe a node's parameters over DDS.

    quattro param list /cartpole/mpc_node
    quattro param get /cartpole/mpc_node horizon
    quattro param set /cartpole/mpc_node solver ilqr_tf
    quattro param describe /cartpole/mpc_node dt

``--domain-id`` (default ``ROS_DOMAIN_ID`` or 0) and ``--timeout`` seconds.
Exit status 0 on success, 1 when the node answers no (not declared, rejected
set), 2 when the node is not found within the timeout. The client itself is
``quattro_ros.middleware.param_client``.
"""
from __future__ import annotations

import sys

from quattro_ros.middleware import params as P
from quattro_ros.middleware.param_client import ParameterClient, visible_nodes
from quattro_ros.middleware.ros_args import parse_value


def configure(parser) -> None:
    parser.add_argument("--domain-id", type=int, default=None, help="ROS domain id (default: ROS_DOMAIN_ID or 0)")
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for the node (default 5)")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="{list,get,set,describe}")
    p = sub.add_parser("list", help="names of the node's parameters")
    p.add_argument("node", help="fully qualified node name, e.g. /cartpole/mpc_node")
    for verb, text in (("get", "print a parameter's value"), ("describe", "print a parameter's descriptor")):
        p = sub.add_parser(verb, help=text)
        p.add_argument("node")
        p.add_argument("name")
    p = sub.add_parser("set", help="set a parameter (VALUE is YAML-typed: 1, 1.0, true, [1.0, 2.0], text)")
    p.add_argument("node")
    p.add_argument("name")
    p.add_argument("value")


def run(args) -> int:
    client = ParameterClient(args.node, args.domain_id)
    try:
        if not client.wait_for_services(args.timeout):
            seen = visible_nodes(client.domain_id)
            print(f"quattro param: node {client.node} not found on ROS domain {client.domain_id} within "
                  f"{args.timeout} s (its parameter services never matched). Nodes seen: "
                  f"{', '.join(seen) if seen else 'none'}", file=sys.stderr)
            return 2
        if args.verb == "list":
            for name in client.list(args.timeout):
                print(name)
            return 0
        if args.verb == "get":
            value = client.get(args.name, args.timeout)
            if value is None:
                print(f"quattro param: {client.node} has no parameter '{args.name}'", file=sys.stderr)
                return 1
            print(_format(value))
            return 0
        if args.verb == "describe":
            d = client.describe(args.name, args.timeout)
            if d.type == P.NOT_SET:
                print(f"quattro param: {client.node} has no parameter '{args.name}'", file=sys.stderr)
                return 1
            print(f"name: {d.name}\ntype: {P.TYPE_NAMES.get(d.type, d.type)}\ndescription: {d.description}\n"
                  f"constraints: {d.additional_constraints}\nread_only: {str(d.read_only).lower()}")
            for r in list(d.floating_point_range) + list(d.integer_range):
                print(f"range: [{r.from_value}, {r.to_value}] step {r.step}")
            return 0
        ok, reason = client.set(args.name, parse_value(args.value), args.timeout)
        if ok:
            print("Set parameter successful")
            return 0
        print(f"Setting parameter failed: {reason}", file=sys.stderr)
        return 1
    except TimeoutError as exc:
        print(f"quattro param: {exc}", file=sys.stderr)
        return 2
    finally:
        client.close()


def _format(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_format(v) for v in value) + "]"
    return str(value)
