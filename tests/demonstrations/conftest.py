from __future__ import annotations

import pytest

# The test modules skip themselves without the 'demos' extra (importorskip),
# so that a missing extra is a skip (or, in CI, a failure) and never a crash of
# pytest while it loads this conftest.


@pytest.fixture(scope="session")
def library():
    from ilrl.demonstrations import PrimitiveLibrary

    return PrimitiveLibrary.default()


@pytest.fixture(scope="session")
def geometry():
    from ilrl.demonstrations import TabletopGeometry

    return TabletopGeometry()
