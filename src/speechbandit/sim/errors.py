"""The simulation layer's exceptions, defined in :mod:`speechbandit.errors`.

A sweep's Dask cluster that cannot be started or reached is an
:class:`~speechbandit.errors.UnavailableError` with ``component="scheduler"``.
"""

from __future__ import annotations

from ..errors import _renamed

__all__: list[str] = []

__getattr__ = _renamed(__name__, "SchedulerError")
