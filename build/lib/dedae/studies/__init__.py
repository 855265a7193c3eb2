"""Stage 8, studies: one job runner (a config to its archive, checkpointed), parameter sweeps on
dask.distributed, the paper's figures through the same runner, and the progress reporter.
May import: dedae.plots and the stages below it.
"""
