"""The graph's QoS descriptions as rclpy profiles, against the profiles spelled out by hand."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from kinestream.core.graph import INPUT, OUTPUT, REAL_TIME, STATUS, VIEWER
from kinestream.nodes.qos_profiles import qos_profile, recording_qos, stream_profile

KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
LAST_1000 = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE
)
LAST_100 = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE
)
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def test_qos_profile_equals_the_profiles_by_hand() -> None:
    assert qos_profile(INPUT) == KEEP_ALL
    assert qos_profile(OUTPUT) == LAST_1000
    assert qos_profile(VIEWER) == LAST_1000
    assert qos_profile(REAL_TIME) == LAST_100
    assert qos_profile(STATUS) == LATCHED


def test_stream_profile_keeps_all_at_rate_zero() -> None:
    assert stream_profile(0.0) == KEEP_ALL
    assert stream_profile(1.0) == LAST_100
    assert stream_profile(0.0) is not stream_profile(0.0)  # a player may change its own


def test_recording_qos_matches_every_offered_profile() -> None:
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    assert recording_qos([LAST_100, LATCHED]) == KEEP_ALL
    assert recording_qos([LATCHED]) == QoSProfile(
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    assert recording_qos([LAST_100, best_effort]) == QoSProfile(
        history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.BEST_EFFORT
    )
    assert recording_qos([]).reliability == ReliabilityPolicy.BEST_EFFORT
