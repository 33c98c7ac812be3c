"""The cloud's preview: top-down and behind views, coloured by RGB, camera path drawn (monorec/cloud_preview.py)."""

import numpy as np
from PIL import Image

from monorec.cloud_preview import BACKGROUND, PANEL, PATH_COLOUR, TITLE_H, render_preview, write_preview
from monorec.ply import VERTEX


def cloud():
    """A green ground strip ahead (y = 1.5 m below the camera) and a blue wall 30 m ahead, to the left."""
    gx, gz = np.meshgrid(np.linspace(-3, 3, 60), np.linspace(5, 25, 200))
    wy, wx = np.meshgrid(np.linspace(-3, 1, 40), np.linspace(-10, -6, 40))
    pts = np.concatenate(
        [
            np.stack([gx.ravel(), np.full(gx.size, 1.5), gz.ravel()], 1),
            np.stack([wx.ravel(), wy.ravel(), np.full(wx.size, 30.0)], 1),
        ]
    )
    v = np.zeros(len(pts), VERTEX)
    v["x"], v["y"], v["z"] = pts.T
    v["green"][: gx.size] = 200
    v["blue"][gx.size :] = 220
    return v


def poses(n=10):
    out = []
    for i in range(n):
        p = np.eye(4)
        p[2, 3] = i * 1.0
        out.append(p)
    return out


def test_preview_shows_points_in_their_colours_and_the_path(tmp_path):
    image = render_preview(cloud(), poses())
    assert image.dtype == np.uint8 and image.shape[1] == 2 * PANEL
    top = image[TITLE_H : TITLE_H + PANEL, :PANEL]
    behind = image[TITLE_H : TITLE_H + PANEL, PANEL:]
    green = (top[..., 1] == 200) & (top[..., 0] == 0)
    blue = (top[..., 2] == 220) & (top[..., 1] == 0)
    assert green.sum() > 1000 and blue.sum() > 20
    # Top-down: forward is up, so the wall (z = 30 m) lies above the ground strip and to its left.
    rows_g, cols_g = np.nonzero(green)
    rows_b, cols_b = np.nonzero(blue)
    assert rows_b.mean() < rows_g.min() and cols_b.mean() < cols_g.min()
    path = np.all(top == PATH_COLOUR, axis=-1)
    assert path.sum() > 20 and cols_g.min() < np.nonzero(path)[1].mean() < cols_g.max()  # the path runs up the strip
    g_behind = (behind[..., 1] == 200) & (behind[..., 0] == 0)
    b_behind = (behind[..., 2] == 220) & (behind[..., 1] == 0)
    assert g_behind.sum() > 1000 and b_behind.sum() > 20
    # From behind: the wall is left of the strip and, rising 3 m above the camera, above its far end.
    assert np.nonzero(b_behind)[1].max() < PANEL / 2 - 30 < np.nonzero(g_behind)[1].mean() < PANEL / 2 + 30
    assert np.nonzero(b_behind)[0].min() < np.nonzero(g_behind)[0].min()
    assert (
        np.any(behind != BACKGROUND, axis=-1).sum()
        == g_behind.sum() + b_behind.sum() + np.all(behind == PATH_COLOUR, axis=-1).sum()
    )
    written = write_preview(tmp_path / "p.png", image)
    assert np.array_equal(np.asarray(Image.open(written)), image)


def test_preview_of_an_empty_cloud_still_draws_the_path():
    image = render_preview(np.zeros(0, VERTEX), poses(3))
    assert np.all(image[TITLE_H : TITLE_H + PANEL, :PANEL] == PATH_COLOUR, axis=-1).sum() > 5
