"""The photo texture's evaluation scores (``lap_model.texture_check``)."""

import numpy as np


def test_registered_psnr_forgives_a_small_shift_and_gain_psnr_a_gain():
    import cv2

    from lap_model import texture_check as measure

    rng = np.random.default_rng(0)
    truth = cv2.GaussianBlur(rng.uniform(0.2, 0.8, (64, 64, 3)).astype(np.float32), (0, 0), 2)
    mask = np.zeros((64, 64), bool)
    mask[8:-8, 8:-8] = True
    assert measure.gain_psnr(truth * np.float32([0.8, 1.1, 0.9]), truth, mask) > 60
    moved = np.roll(truth, 1, axis=0)  # one texel down
    plain, registered = measure.gain_psnr(moved, truth, mask), measure.registered_psnr(moved, truth, mask)
    assert registered > plain + 10 and registered > 45, (plain, registered)
