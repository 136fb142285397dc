"""Fixtures shared by the whole test suite."""

from __future__ import annotations

import warnings

import pytest

from mew.errors import MewWarning


@pytest.fixture(autouse=True, scope="session")
def _one_blas_thread():
    # The matrices in the tests are small (<= 500): threaded BLAS only fights the other processes on
    # the machine (measured: 14 s -> 0.4 s for the same reduction on 2 busy cores).
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        yield
        return
    with threadpool_limits(1):
        yield


@pytest.fixture
def quiet_mew_warnings():
    """Ignore MewWarning (e.g. the n = 0 exclusion) during one test; ``pytest.warns`` still sees it.

    Opted into per module with ``pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")``.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MewWarning)
        yield
