"""The graph's QoS descriptions (:class:`kinestream.core.graph.Qos`) as rclpy QoS profiles."""

from __future__ import annotations

from typing import TYPE_CHECKING

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from kinestream.core.graph import INPUT, Qos, stream_qos

if TYPE_CHECKING:
    from collections.abc import Sequence


def qos_profile(qos: Qos) -> QoSProfile:
    """The rclpy profile of ``qos`` (rclpy's defaults for the policies it leaves out)."""
    return QoSProfile(
        reliability=ReliabilityPolicy[qos.reliability.upper()],
        durability=DurabilityPolicy[qos.durability.upper()],
        history=HistoryPolicy[qos.history.upper()],
        depth=qos.depth,
    )


def stream_profile(rate: float) -> QoSProfile:
    """What a streamer offers at ``rate`` (:func:`kinestream.core.graph.stream_qos`)."""
    return qos_profile(stream_qos(rate))


def recording_qos(offered: Sequence[QoSProfile]) -> QoSProfile:
    """QoS of a recorder's subscription that matches every offered profile and loses nothing.

    Reliable when every publisher is reliable (best effort otherwise), transient
    local when every publisher is, and KEEP_ALL so that a message acknowledged to
    the publisher stays queued until the recorder has taken it.
    """
    reliable = bool(offered) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    durable = bool(offered) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered
    )
    return qos_profile(
        INPUT._replace(
            reliability='reliable' if reliable else 'best_effort',
            durability='transient_local' if durable else 'volatile',
        )
    )
