"""One small builder per kind of Blender datablock (in the style of glTF-Blender-IO's importer: one
module per datablock), composed by :func:`..scene.build_reconstruction`.

Every builder takes plain values (arrays, the ``lap_model`` dataclasses) and a ``created`` list: it
appends each datablock it makes, first thing, so that a failure later can remove all of them.
"""
