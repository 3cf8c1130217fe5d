"""Numerics of ReflectScan (no Qt, no serial line): one subpackage per stage of the method.

Layered bottom up (import-linter checks it): ``errors``; ``progress`` and ``parallel``;
``session`` (folders, rig, images); ``scene`` (range mesh, rays, normals, form factors,
radiosity, shading); ``selection``; then ``estimation``, ``relight``, ``export`` and ``sim``.
docs/method.md names the module of each step.
"""
