"""Stage 9, bench: speed against error (``dedae bench``): the bench scenes and their references, the
work-precision ladder, the paper's shooting method as a baseline, and the sweep's overhead.
May import: dedae.studies and the stages below it.
"""
