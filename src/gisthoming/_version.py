"""The version of gisthoming (also in ``pyproject.toml``); importing it imports nothing else."""

__version__ = "0.1.0"
