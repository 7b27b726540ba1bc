from __future__ import annotations

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("gymnasium")
pytest.importorskip("hmmlearn")

from ilrl.tasks.tabletop import PrimitiveLibrary, TabletopGeometry, TabletopStackEnv


@pytest.fixture
def env():
    e = TabletopStackEnv()
    yield e
    e.close()


@pytest.fixture(scope="session")
def library() -> PrimitiveLibrary:
    return PrimitiveLibrary.default()


@pytest.fixture(scope="session")
def geometry() -> TabletopGeometry:
    return TabletopGeometry()
