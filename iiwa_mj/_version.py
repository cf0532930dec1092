"""The package version, in one place (read by hatch at build time and by ``iiwa_mj.__version__``)."""

__version__ = "0.1.0"
