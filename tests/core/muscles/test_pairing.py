"""Kinematics and torques paired by stamp, on hand-made streams."""

from __future__ import annotations

from typing import TYPE_CHECKING

from kinestream.core.muscles import pairing
from kinestream.core.muscles.pairing import Pair, StampPairing

if TYPE_CHECKING:
    import pytest


def test_pairing_either_stream_first() -> None:
    pairs: StampPairing[str, str] = StampPairing()
    assert pairs.add_kinematics(0.01, 'k1') is None
    assert pairs.add_torques(0.01, 't1') == Pair('k1', 't1')
    assert pairs.add_torques(0.02, 't2') is None
    assert pairs.add_kinematics(0.02, 'k2') == Pair('k2', 't2')
    assert pairs.waiting == (0, 0)
    assert pairs.dropped == 0


def test_pairing_stamps_compared_in_nanoseconds() -> None:
    pairs: StampPairing[str, str] = StampPairing()
    pairs.add_kinematics(0.1 + 0.2, 'k')
    assert pairs.add_torques(0.3, 't') == Pair('k', 't')  # 0.30000000000000004 s: the same ns


def test_pairing_repeated_stamps_pair_pass_with_pass() -> None:
    pairs: StampPairing[str, str] = StampPairing()
    # a loop while the torques lag: the kinematics of two passes wait
    for name, stamp in (('k0 pass 1', 0.0), ('k1 pass 1', 0.01), ('k0 pass 2', 0.0)):
        assert pairs.add_kinematics(stamp, name) is None
    assert pairs.add_torques(0.0, 't0 pass 1') == Pair('k0 pass 1', 't0 pass 1')
    assert pairs.add_torques(0.01, 't1 pass 1') == Pair('k1 pass 1', 't1 pass 1')
    assert pairs.add_torques(0.0, 't0 pass 2') == Pair('k0 pass 2', 't0 pass 2')
    assert pairs.dropped == 0


def test_pairing_torques_without_kinematics_dropped_and_counted() -> None:
    pairs: StampPairing[str, str] = StampPairing()
    assert pairs.add_torques(0.0, 't0') is None  # its kinematics never come
    assert pairs.add_torques(0.01, 't1') is None
    assert pairs.dropped == 0  # not yet known
    assert pairs.add_kinematics(0.01, 'k1') == Pair('k1', 't1')
    assert pairs.dropped == 1
    assert pairs.waiting == (0, 0)
    # the same when the later kinematics came first: waiting torques before the pair go
    pairs.add_kinematics(0.03, 'k3')
    pairs.add_torques(0.02, 't2')
    assert pairs.add_torques(0.03, 't3') == Pair('k3', 't3')
    assert pairs.dropped == 2


def test_pairing_kinematics_without_torques_let_go_uncounted() -> None:
    pairs: StampPairing[str, str] = StampPairing()
    pairs.add_kinematics(0.0, 'k0')
    pairs.add_kinematics(0.01, 'k1')
    pairs.add_kinematics(0.02, 'k2')
    assert pairs.add_torques(0.01, 't1') == Pair('k1', 't1')
    assert pairs.waiting == (1, 0)  # k2 waits for its torques
    assert pairs.add_kinematics(0.03, 'k3') is None
    assert pairs.add_torques(0.03, 't3') == Pair('k3', 't3')
    assert pairs.waiting == (0, 0)
    assert pairs.dropped == 0


def test_pairing_refused_torques_counted_as_dropped() -> None:
    pairs: StampPairing[str, str] = StampPairing()
    pairs.refuse()
    assert pairs.dropped == 1
    assert pairs.waiting == (0, 0)


def test_pairing_memory_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pairing, 'PENDING', 2)
    pairs: StampPairing[str, str] = StampPairing()
    for k in range(3):
        pairs.add_torques(k, f't{k}')
    assert (pairs.waiting, pairs.dropped) == ((0, 2), 1)  # the oldest torques dropped
    assert pairs.add_kinematics(0.0, 'k0') is None  # its torques went
    pairs.add_kinematics(10.0, 'k10')
    pairs.add_kinematics(11.0, 'k11')
    assert pairs.waiting == (2, 2)  # the oldest kinematics let go
    assert pairs.add_torques(0.0, 't0 again') is None
    assert pairs.add_torques(10.0, 't10') == Pair('k10', 't10')
    assert pairs.dropped == 4  # t1 (the bound), then t2 and t0 again, before the pair
