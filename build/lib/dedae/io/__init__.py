"""Stage 6, io: the user's files. Config schema, defaults and validation (config), numerics.accuracy resolved
into cells and tolerances (accuracy), HDF5 archives written atomically and read back (archive).
May import: dedae.analyses and the stages below it (an archive stores a Result).
"""
