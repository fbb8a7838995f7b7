"""Who can reach the graph: this host only, unless the user asks for the network.

The discovery range is ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (or a launch
script's ``--discovery-range``), LOCALHOST when unset. rmw_fastrtps's own
LOCALHOST only limits discovery to this host's address: its UDP sockets are
bound to 0.0.0.0, so a participant on another host (or in a network
namespace) that sends to this machine's address is still discovered and
heard. For LOCALHOST (and OFF) kinestream therefore installs its Fast DDS
profile, ``fastdds_localhost.xml`` beside this module, through
``FASTDDS_DEFAULT_PROFILES_FILE``: shared memory and UDP on 127.0.0.1 only,
discovery by unicast to 127.0.0.1. rmw_fastrtps adds a UDP transport on every
interface of its own for LOCALHOST, so the middleware's range is then left to
the profile (``SYSTEM_DEFAULT``); the graph still reaches exactly this host.

SUBNET and SYSTEM_DEFAULT are explicit choices: the profile is not installed
and a warning says that the graph is open to the network. A
``FASTDDS_DEFAULT_PROFILES_FILE`` of the user's own is respected (with a
warning too). ``KINESTREAM_NETWORK`` records the decision (``host`` or
``open``) so that the node processes of a launch script inherit it as it is
and warn no more.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Mapping

PROFILE = Path(__file__).with_name('fastdds_localhost.xml')
DISCOVERY_RANGES = ('LOCALHOST', 'SUBNET', 'OFF', 'SYSTEM_DEFAULT')
RANGE_VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
PROFILE_VARIABLE = 'FASTDDS_DEFAULT_PROFILES_FILE'
DECISION_VARIABLE = 'KINESTREAM_NETWORK'
HOST, OPEN = 'host', 'open'


def network_environment(
    environ: Mapping[str, str], *, discovery_range: str | None = None
) -> tuple[dict[str, str], str | None]:
    """The environment of a node process, and a warning to print when the graph is open.

    Args:
        environ: the environment to start from (``os.environ``).
        discovery_range: one of :data:`DISCOVERY_RANGES`, over the
            environment's; None: the environment's, LOCALHOST when unset.

    Returns:
        The environment (a copy) with the profile installed or not (module
        docstring), and the warning, None when the graph stays on this host
        or the decision was made before (``KINESTREAM_NETWORK``).

    Raises:
        ValueError: a discovery range that is none of :data:`DISCOVERY_RANGES`.

    """
    env = dict(environ)
    if discovery_range is None:
        decided = env.get(DECISION_VARIABLE)
        if decided == OPEN or (decided == HOST and env.get(PROFILE_VARIABLE) == str(PROFILE)):
            return env, None
        wanted = env.get(RANGE_VARIABLE) or 'LOCALHOST'
        origin = RANGE_VARIABLE
    else:
        wanted, origin = discovery_range, 'discovery range'
    if wanted not in DISCOVERY_RANGES:
        msg = f'{origin} {wanted!r}: expected one of {", ".join(DISCOVERY_RANGES)}'
        raise ValueError(msg)
    env[RANGE_VARIABLE] = wanted
    own = env.get(PROFILE_VARIABLE, '')
    if own and Path(own) != PROFILE:
        env[DECISION_VARIABLE] = OPEN
        return env, (
            f'{PROFILE_VARIABLE}={own}: Fast DDS takes its transports from that file; '
            'the graph is on this host only if that file says so'
        )
    if wanted in ('LOCALHOST', 'OFF'):
        env[PROFILE_VARIABLE] = str(PROFILE)
        if wanted == 'LOCALHOST':
            env[RANGE_VARIABLE] = 'SYSTEM_DEFAULT'  # the profile's range: this host only
        env[DECISION_VARIABLE] = HOST
        return env, None
    env[DECISION_VARIABLE] = OPEN
    env.pop(PROFILE_VARIABLE, None)  # ours, from a graph on this host: not for an open one
    return env, (
        f'{RANGE_VARIABLE}={wanted}: the graph is open to the network: any host there can '
        "discover every topic and publish on it (the ride safety monitor's input included); "
        'LOCALHOST, the default, keeps it on this host'
    )
