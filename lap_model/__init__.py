"""LAP Face: learn to aggregate and personalise a 3D face from a photo collection (CVPR 2021).

This package never imports bpy.  The public API is in :mod:`lap_model.reconstruct`.
"""

__version__ = "0.15.0"
