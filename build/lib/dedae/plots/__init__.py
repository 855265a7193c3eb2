"""Stage 7, plots: figures of runs, curves and studies from Results and archives.
May import: dedae.io and the stages below it.
"""
