"""Stage 3, static: equilibria at frozen dashpots.

The equilibrium problem and its exact derivatives (problem), stability (indicator, Morse index, soft mode),
one bordered Newton (newton), descent and landing (descent), continuation of curves and voltage paths
(continuation), extrema (scan then Brent) and all equilibria at a pressure (equilibria).
May import: dedae.model, dedae.discrete.
"""
