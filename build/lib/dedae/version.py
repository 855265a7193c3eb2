"""The version of dedae: its one source (the package metadata reads it from here)."""

__version__ = "0.2.0.dev0"
