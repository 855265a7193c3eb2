"""Stage 1, model: the continuum physics, nothing discrete.

The material law (Gent springs, Maxwell branches, ideal dielectric under voltage control) and the loads (the
air under the membrane, voltage programs).
May import: nothing of dedae.
"""
