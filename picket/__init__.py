"""picket's shared pure core: geometry, seeded randomness, registries and typed config.

Nothing here imports Zenoh, Rerun or the simulator; both ``agents/`` and ``world/`` may use it.
"""
