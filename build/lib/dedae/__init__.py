"""dedae: viscoelastic dielectric-elastomer balloon instabilities as an index-1 DAE on SUNDIALS IDA.

Notebook use::

    import dedae
    result = dedae.run("configs/default.yaml", overrides=["voltage.phi=0.11"])   # -> dedae.analyses.result.Result
    again = dedae.load("outputs/default.h5")                                      # archive -> Result

Nothing heavy is imported until one of these is called.
"""

import logging as _logging

from dedae.version import __version__

# a library logs, the application configures: silent unless the caller (or ``dedae -v``) sets up logging
_logging.getLogger("dedae").addHandler(_logging.NullHandler())

__all__ = ["__version__", "run", "load", "load_config", "info"]


def load_config(path_or_mapping, overrides=()):
    """Validated, fully resolved config (:class:`dedae.io.config.Config`) from a YAML path or a mapping."""
    from dedae.io.config import load_config as _load_config

    return _load_config(path_or_mapping, overrides)


def run(config_or_path, overrides=(), **kw):
    """Run a scene: ``config_or_path`` is a Config, a YAML path or a mapping of config keys.

    Keyword arguments (``observer``: a :class:`dedae.analyses.observer.Observer`) go to
    :func:`dedae.studies.job.run_config`. Returns a Result; nothing is written (use
    :func:`dedae.io.archive.write` or the CLI for an archive).
    """
    from dedae.io.config import Config
    from dedae.studies.job import run_config

    if not isinstance(config_or_path, Config) or overrides:
        config_or_path = load_config(config_or_path, overrides)
    return run_config(config_or_path, **kw)


def load(path):
    """Read an archive written by ``dedae run`` back into a :class:`dedae.analyses.result.Result`."""
    from dedae.io.archive import load as _load

    return _load(path)


def info(path):
    """The ``dedae info --json`` summary of an archive, as a dict."""
    from dedae.io.archive import info as _info

    return _info(path)
