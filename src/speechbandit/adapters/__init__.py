"""Adapters between a policy's arms and a robot: one subpackage per backend.

Each adapter is a context manager with ``close()``, raises subclasses of
:class:`speechbandit.AdapterError`, and names the extra to install when its
optional dependency is missing.
"""
