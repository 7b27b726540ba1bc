from __future__ import annotations

import pytest

# The test modules skip themselves without the 'sim' or 'demos' extra (importorskip).


@pytest.fixture
def env():
    from ilrl.tasks.panda import PandaShelfEnv

    e = PandaShelfEnv()
    yield e
    e.close()


@pytest.fixture(scope="module")
def shared_env():
    from ilrl.tasks.panda import PandaShelfEnv

    e = PandaShelfEnv()
    yield e
    e.close()
