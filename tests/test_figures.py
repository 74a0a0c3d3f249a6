"""quadjax.figures: plots written as palette PNGs, the same picture in fewer bytes."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from quadjax import figures  # noqa: E402


def _figure():
    fig, ax = plt.subplots(figsize=(4, 3))
    t = np.linspace(0, 10, 500)
    for k in range(4):
        ax.plot(t, np.sin(t + k), label=f"seed {k}")
    ax.legend()
    return fig


def test_save_png_writes_a_smaller_palette_png_of_the_same_picture(tmp_path):
    fig = _figure()
    fig.savefig(tmp_path / "plain.png", dpi=100)
    figures.save_png(fig, tmp_path / "small.png", dpi=100)
    plt.close(fig)
    plain, small = Image.open(tmp_path / "plain.png"), Image.open(tmp_path / "small.png")
    assert small.mode == "P" and small.size == plain.size
    assert (tmp_path / "small.png").stat().st_size < 0.7 * (tmp_path / "plain.png").stat().st_size
    a = np.asarray(plain.convert("RGB"), dtype=int)
    b = np.asarray(small.convert("RGB"), dtype=int)
    assert np.abs(a - b).max(axis=-1).mean() < 2.0  # the same picture to the eye


def test_shrink_rewrites_rgba_pngs_and_leaves_palette_ones(tmp_path):
    fig = _figure()
    fig.savefig(tmp_path / "a.png", dpi=100)
    plt.close(fig)
    before, after = figures.shrink(tmp_path / "a.png")
    assert after < before and Image.open(tmp_path / "a.png").mode == "P"
    assert figures.shrink(tmp_path / "a.png") == (after, after)
    assert figures.main([str(tmp_path / "a.png")]) == 0
