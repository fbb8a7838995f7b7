"""Python classes of ROS 2 message types, from their names."""

from __future__ import annotations

import importlib
from typing import Any

from kinestream.core.bag.msgdefs import split_type
from kinestream.core.errors import KinestreamError


def message_class(type_name: str) -> type[Any]:
    """The generated class of ``package/msg/Type``.

    Raises:
        KinestreamError: the package is not installed or has no such message.

    """
    package, name = split_type(type_name)
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)  # type: ignore[no-any-return]
    except (ImportError, AttributeError) as err:
        msg = f'{type_name}: no installed Python interface ({err})'
        raise KinestreamError(msg) from err
