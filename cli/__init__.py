"""Command-line interface, installed as ``formation.cli``."""
