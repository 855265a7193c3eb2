"""dedae: viscoelastic dielectric-elastomer balloon instabilities as an index-1 DAE on SUNDIALS IDA.

From Python::

    import dedae
    result = dedae.run("fig09_constant_phi012_vc275", overrides=["numerics.cells=40"], archive="run.h5")
    result                      # Result('fig09_constant_phi012_vc275', transient, 'complete', ...)
    result.config.get("voltage.phi")
    ds = result.to_xarray()     # xarray.Dataset over t (the optional xarray extra)
    ds["V"].interp(t=0.5)
    again = dedae.load("run.h5")
    study = dedae.load_study("outputs/studies/study_fig12_fig15")   # a finished study: table and xarray

Nothing heavy is imported until one of these is called.
"""

import logging as _logging

from dedae.version import __version__

# a library logs, the application configures: silent unless the caller (or ``dedae -v``) sets up logging
_logging.getLogger("dedae").addHandler(_logging.NullHandler())

__all__ = ["__version__", "run", "load", "load_config", "load_study", "info", "scenes"]


def load_config(path_or_mapping, overrides=()):
    """Validated, fully resolved config (:class:`dedae.io.config.Config`) from a YAML path or a mapping."""
    from dedae.io.config import load_config as _load_config

    return _load_config(path_or_mapping, overrides)


def run(config, overrides=(), archive=None, **kw):
    """Run a scene and return its :class:`dedae.analyses.result.Result` (with ``Result.config``).

    ``config``: a :class:`dedae.io.config.Config`, a YAML path, the name of a shipped scene (:func:`scenes`)
    or a mapping of config keys. ``overrides``: ``"key=value"`` strings or ``(key, value)`` pairs, as
    ``--set``. ``archive``: a path writes the HDF5 archive there, checkpointed during the run like ``dedae
    run``'s (None: nothing is written; ``Result.save`` can write it later). Other keyword arguments
    (``observer``: a :class:`dedae.analyses.observer.Observer`) go to :func:`dedae.studies.job.run_config`.
    Bad input, or an ``archive`` path that is an existing file other than a dedae archive, raises
    :class:`dedae.io.config.ConfigError` (the file is left untouched).
    """
    from dedae.io.config import Config
    from dedae.studies import job

    cfg = config
    if not isinstance(cfg, Config) or overrides:
        cfg = load_config(cfg, overrides)
    if archive is None:
        return job.run_config(cfg, **kw)
    if kw:  # the archive's own observer writes the checkpoints
        raise TypeError(f"dedae.run: {', '.join(kw)} cannot be combined with archive=")
    import os

    from dedae.io.archive import check_replaceable

    # as dedae run -o: never write over a user's file (a non-archive, or the scene's own config)
    check_replaceable(archive, "archive", protect=(cfg.source,) if cfg.source else ())
    folder = os.path.dirname(os.path.abspath(os.fspath(archive)))
    os.makedirs(folder, exist_ok=True)
    return job.run_to_archive(cfg, os.fspath(archive), {"command": "dedae.run", "cwd": os.getcwd(),
                                                        "config_file": cfg.source})


def scenes():
    """The shipped scenes and studies (:class:`dedae.io.scenes.Scene`: name, kind, description, path)."""
    from dedae.io.scenes import shipped_scenes

    return shipped_scenes()


def load_study(folder):
    """A finished study (the folder ``dedae sweep`` wrote, or its ``study.h5``) as a
    :class:`dedae.studies.table.StudyTable`: ``.rows``, ``.to_pandas()``, ``.to_xarray()`` over its varied keys."""
    from dedae.studies.table import load_study_table

    return load_study_table(folder)


def load(path):
    """Read an archive written by ``dedae run`` back into a :class:`dedae.analyses.result.Result`."""
    from dedae.io.archive import load as _load

    return _load(path)


def info(path):
    """The ``dedae info --json`` summary of an archive, as a dict."""
    from dedae.io.archive import info as _info

    return _info(path)
