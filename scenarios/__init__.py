"""Scenarios bundled with the package (``formation simulate paper``)."""
