"""One operator per module; ``classes`` collects them for registration."""

from . import (
    add_photos,
    cancel,
    clear_photos,
    export_asset,
    reconstruct,
    remove_photo,
    remove_reconstruction,
    render_check,
)

classes = (
    *add_photos.classes,
    *remove_photo.classes,
    *clear_photos.classes,
    *reconstruct.classes,
    *cancel.classes,
    *render_check.classes,
    *export_asset.classes,
    *remove_reconstruction.classes,
)
