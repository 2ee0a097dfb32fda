"""The GIF writer against matplotlib's own full render of each frame."""

from itertools import pairwise
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image, ImageSequence

from heeltoe_planner.figures import write_gif

FRAMES = range(0, 12, 3)


def sliding_line_figure():
    """A constrained-layout figure whose line moves under a legend (clear of the spines, which are
    drawn over lines) and whose title changes."""
    figure = Figure(figsize=(4, 3), layout="constrained")
    FigureCanvasAgg(figure)
    axis = figure.add_subplot()
    axis.set(xlim=(0.0, 1.0), ylim=(0.0, 1.0), xlabel="x (m)")
    line = axis.plot([], [], linewidth=6, label="moving")[0]
    axis.legend(loc="upper left", framealpha=0.8)
    title = axis.set_title("")

    def update(frame: int) -> None:
        line.set_data([0.05, 0.05 + 0.08 * frame], [0.95, 0.1])
        title.set_text(f"frame {frame}")

    return figure, update, [line, title, axis.get_legend()]


def full_render(frame: int) -> np.ndarray:
    """Frame ``frame`` of a fresh figure laid out and rendered whole, as FuncAnimation would, as RGB."""
    figure, update, _ = sliding_line_figure()
    update(frame)
    figure.canvas.draw()
    return np.asarray(figure.canvas.buffer_rgba())[:, :, :3].astype(int)


def test_each_gif_frame_is_the_full_render_of_that_frame(tmp_path: Path) -> None:
    path = tmp_path / "sliding.gif"
    figure, update, moving = sliding_line_figure()
    write_gif(figure, update, moving, FRAMES, path, fps=20.0)
    gif = Image.open(path)
    assert gif.info["duration"] == 50 and gif.info["loop"] == 0
    images = [np.asarray(image.convert("RGB")).astype(int) for image in ImageSequence.Iterator(gif)]
    assert len(images) == len(FRAMES)
    for frame, image in zip(FRAMES, images):
        expected = full_render(frame)
        assert image.shape == expected.shape
        # GIF keeps at most 256 colours: antialiased edge pixels may take a neighbouring colour.
        differing = np.abs(image - expected).max(axis=2) > 40
        assert differing.sum() <= 10, (frame, differing.sum())
    # Each frame differs from the others where the line moved (not one frame repeated).
    assert all(np.abs(a - b).max() > 100 for a, b in pairwise(images))
