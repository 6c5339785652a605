import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from raycam.capture.checkerboard import checkerboard_points, detect_checkerboard  # noqa: E402
from raycam.capture.datasets import load_bouguet_mono  # noqa: E402


def render_board(columns, rows, square_px, offset=(20, 30)):
    h = (rows + 1) * square_px + 2 * offset[1]
    w = (columns + 1) * square_px + 2 * offset[0]
    img = np.full((h, w), 255, np.uint8)
    for j in range(rows + 1):
        for i in range(columns + 1):
            if (i + j) % 2 == 0:
                y0, x0 = offset[1] + j * square_px, offset[0] + i * square_px
                img[y0:y0 + square_px, x0:x0 + square_px] = 0
    # corner (i, j) of the inner grid sits between pixels: at offset + (i+1)*square - 0.5
    truth = np.array([[offset[0] + (i + 1) * square_px - 0.5, offset[1] + (j + 1) * square_px - 0.5]
                      for j in range(rows) for i in range(columns)])
    return cv2.GaussianBlur(img, (5, 5), 1.0), truth


def test_synthetic_board_subpixel():
    img, truth = render_board(7, 5, 30)
    det = detect_checkerboard(img, 7, 5, square_size=0.03)
    assert det.found
    # the detector may start from either end of the symmetric board: compare as sets
    d = np.linalg.norm(det.pixels[:, None] - truth[None], axis=-1).min(axis=1)
    assert d.max() < 0.2
    assert np.allclose(det.points, checkerboard_points(7, 5, 0.03))


def test_not_found_is_a_result():
    det = detect_checkerboard(np.full((100, 100), 128, np.uint8), 7, 5)
    assert not det.found and det.pixels.shape == (0, 2)


def test_errors():
    with pytest.raises(ValueError, match="columns must be an integer >= 2"):
        detect_checkerboard(np.zeros((10, 10), np.uint8), 1, 5)
    with pytest.raises(ValueError, match="square_size"):
        detect_checkerboard(np.zeros((10, 10), np.uint8), 3, 5, square_size=0)
    with pytest.raises(ValueError, match="image must have shape"):
        detect_checkerboard(np.zeros(10, np.uint8), 3, 5)


def test_real_images_match_bouguet_corners(real_data):
    ds = load_bouguet_mono(real_data)
    diffs, offsets = [], []
    for view in ds.views[:5]:
        img = cv2.imread(str(ds.folder / view.image), cv2.IMREAD_GRAYSCALE)
        det = detect_checkerboard(img, 12, 13, square_size=30.0)
        assert det.found, view.image
        nearest = np.linalg.norm(det.pixels[:, None] - view.pixels[None], axis=-1).argmin(axis=1)
        dv = det.pixels - view.pixels[nearest]
        diffs.append(np.linalg.norm(dv, axis=1))
        offsets.append(dv.mean(axis=0))
    diffs = np.concatenate(diffs)
    # Two detectors on the same corners agree to a fraction of a pixel (random, ~0.2 px) ...
    assert np.median(diffs) < 0.35 and np.percentile(diffs, 98) < 1.0
    # ... and share the pixel convention ((0,0) = centre of the top-left pixel): no systematic
    # offset near the 0.5 px a 1-based or corner-origin convention would give
    assert np.abs(np.mean(offsets, axis=0)).max() < 0.2
