from __future__ import annotations

import pytest

# The test modules skip themselves without the 'sim' or 'demos' extra
# (importorskip), so that a missing extra is a skip (or, in CI, a failure) and
# never a crash of pytest while it loads this conftest.


@pytest.fixture
def env():
    from ilrl.tasks.tabletop import TabletopStackEnv

    e = TabletopStackEnv()
    yield e
    e.close()


@pytest.fixture(scope="session")
def library():
    from ilrl.tasks.tabletop import PrimitiveLibrary

    return PrimitiveLibrary.default()


@pytest.fixture(scope="session")
def geometry():
    from ilrl.tasks.tabletop import TabletopGeometry

    return TabletopGeometry()
