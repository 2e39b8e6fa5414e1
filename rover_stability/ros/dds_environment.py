"""The one DDS environment policy of every process this package starts or runs in (no rclpy import).

DDS never announces on the machine's network interfaces: ROS_AUTOMATIC_DISCOVERY_RANGE is
LOCALHOST and the variables that would widen discovery or change the middleware are removed.
The domain is the caller's ROS_DOMAIN_ID when it set one (not 0, which every ROS default uses),
else a tool's own default, else one from the process id in 1..100 that is never
RESERVED_DOMAIN_ID (the domain of .ci/run and ``make``).
"""
from __future__ import annotations

import os
from collections.abc import MutableMapping
from typing import Optional

#: The domain .ci/run and the Makefile use for themselves.
RESERVED_DOMAIN_ID = 42
#: Variables that would make DDS leave localhost or change the middleware.
REMOVED_VARIABLES: tuple[str, ...] = ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY")


def localhost_only(env: MutableMapping[str, str] = os.environ) -> None:
    """Keep DDS discovery on this machine (in `env`, default this process's environment)."""
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    for name in REMOVED_VARIABLES:
        env.pop(name, None)


def domain_id(default: Optional[int] = None, env: MutableMapping[str, str] = os.environ) -> int:
    """The domain to use: `env`'s ROS_DOMAIN_ID when set and not 0, else `default`, else one
    from the process id (1..100, never RESERVED_DOMAIN_ID)."""
    value = env.get("ROS_DOMAIN_ID", "")
    if value.isdigit() and int(value) != 0:
        return int(value)
    if default is not None:
        return int(default)
    d = 1 + os.getpid() % 100
    return d if d != RESERVED_DOMAIN_ID else RESERVED_DOMAIN_ID + 1


def apply(default_domain: Optional[int] = None, env: MutableMapping[str, str] = os.environ,
          domain: Optional[int] = None) -> int:
    """localhost_only and ROS_DOMAIN_ID (`domain` if given, else :func:`domain_id`) in `env`;
    returns the domain."""
    localhost_only(env)
    chosen = int(domain) if domain is not None else domain_id(default_domain, env)
    env["ROS_DOMAIN_ID"] = str(chosen)
    return chosen
