"""Built-in plug-ins, installed as ``formation.plugins``.

Each is registered through the project's own ``[project.entry-points]``
groups in ``pyproject.toml``, exactly as a third party's plug-in would be.
"""
