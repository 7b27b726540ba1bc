from __future__ import annotations

import pytest

# The test modules skip themselves without the 'sim' extra (importorskip), so
# that a missing extra is a skip (or, in CI, a failure) and never a crash of
# pytest while it loads this conftest.


@pytest.fixture
def env():
    from ilrl.envs import TabletopStackEnv

    e = TabletopStackEnv()
    yield e
    e.close()
