"""Errors a user can cause through the objects they name or the meshes they hand in."""

from __future__ import annotations


class ObjectError(ValueError):
    """An object name, mesh file or physical parameter that cannot be used, with why."""
