"""A frame's status: the strings messages and bags carry."""

from __future__ import annotations

from kinestream.core.muscles.recruitment.solution import SolverStatus


def test_solution_statuses_are_the_strings_of_messages() -> None:
    assert [s.value for s in SolverStatus] == ['solved', 'overflow', 'invalid', 'failed']
    assert str(SolverStatus.OVERFLOW) == 'overflow'
    assert f'recruitment {SolverStatus.INVALID}' == 'recruitment invalid'
    assert SolverStatus('failed') is SolverStatus.FAILED
    assert SolverStatus.SOLVED == 'solved'
