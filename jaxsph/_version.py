"""The package version (its own module, so that modules of every layer can
read it without importing the package's public API)."""

__version__ = "0.1.0"
