"""The EHA bus protocol: the DBC files shipped with the package and their loader.

``eha.dbc`` is the only definition of the protocol (CAN FD, 1 Mbit/s nominal,
5 Mbit/s data phase; see ``README.md`` next to it). Code takes frame IDs,
scaling, ranges and cycle times from the database returned here.

>>> db = load_database()
>>> db.get_message_by_name("CTRL_InverterCmd").cycle_time
1
"""

from __future__ import annotations

# first, before cantools imports python-can: python-can without its MF4 start-up import
from can_db import canimport  # noqa: F401

# isort: split
from importlib import resources

import cantools
import cantools.database

#: File name of the CAN FD database inside this package.
FD_DBC = "eha.dbc"


class DbcError(ValueError):
    """The packaged database was asked for in a form it does not have, or is not a CAN
    database (``eha_ctrl.errors.ProtocolError`` derives from it)."""


def dbc_path(fd: bool = True) -> str:
    """Return the file-system path of the packaged DBC (``fd=True``: the CAN FD database).

    Raises :class:`DbcError` for ``fd=False``: no classic-CAN
    variant is shipped, because a 1 kHz loop does not fit a classic bus below 50 % load.
    """
    if not fd:
        raise DbcError(
            "can_db: expected fd=True (only the CAN FD database eha.dbc is shipped; "
            "classic CAN cannot carry the 1 kHz loop below 50 % load, see can_db/README.md), "
            "but got fd=False"
        )
    return str(resources.files(__package__).joinpath(FD_DBC))


def load_database(fd: bool = True) -> cantools.database.Database:
    """Load the packaged DBC with cantools (``database_format='dbc'``, ``strict=True``).

    Each call parses the file again and returns a new database object.
    """
    db = cantools.database.load_file(dbc_path(fd), database_format="dbc", strict=True)
    if not isinstance(db, cantools.database.Database):  # pragma: no cover - dbc is always CAN
        raise DbcError(f"can_db: expected a CAN database, but got {type(db).__name__}")
    return db
