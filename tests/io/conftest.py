"""Fixtures of the I/O tests."""

from __future__ import annotations

import pytest

import can_db
from eha_ctrl.io.codec import Codec
from eha_ctrl.io.e2e import E2E


@pytest.fixture(scope="session")
def db():
    return can_db.load_database()


@pytest.fixture(scope="session")
def codec(db):
    return Codec(db)


@pytest.fixture(scope="session")
def e2e(codec):
    return E2E(codec)
