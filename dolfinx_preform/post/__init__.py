"""Post-processing: fiber angle, pictures.

``fiber_angle`` imports DOLFINx; ``plot`` does not.
"""
