"""Checks on drawn Matplotlib figures shared by the figure and pipeline tests."""
import matplotlib.text
import numpy as np


def _finite_artists(ax):
    n = 0
    for line in ax.get_lines():
        x, y = (np.asarray(a, float) for a in line.get_data())
        if x.size > 1 and np.isfinite(x).any() and np.isfinite(y).any():
            n += 1
    for coll in ax.collections:
        off = np.asarray(coll.get_offsets(), float)
        if off.size and np.isfinite(off).all(axis=1).any():
            n += 1
    return n


def overlapping_texts(fig, pad_px: float = 0.5):
    """Pairs of visible, non-empty text artists (titles, axis labels, tick labels, annotations, legend
    entries) of a drawn figure whose bounding boxes overlap by more than ``pad_px`` pixels; [] if none."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    # Text only: a legend's TextArea wraps its Text and would pair with it
    texts = [t for t in fig.findobj(matplotlib.text.Text) if t.get_visible() and str(t.get_text()).strip()]
    texts = list({id(t): t for t in texts}.values())       # findobj may reach an artist twice
    # tick labels outside the view interval are kept by Matplotlib but not drawn: leave them out
    hidden = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            drawn = {id(lab) for tk in axis._update_ticks() for lab in (tk.label1, tk.label2)}
            for tk in axis.get_major_ticks() + axis.get_minor_ticks():
                hidden |= {id(lab) for lab in (tk.label1, tk.label2) if id(lab) not in drawn}
    texts = [t for t in texts if id(t) not in hidden]
    boxes = [(t, t.get_window_extent(renderer)) for t in texts]
    out = []
    for i, (t1, b1) in enumerate(boxes):
        for t2, b2 in boxes[i + 1:]:
            w = min(b1.x1, b2.x1) - max(b1.x0, b2.x0)
            h = min(b1.y1, b2.y1) - max(b1.y0, b2.y0)
            if w > pad_px and h > pad_px:
                out.append((t1.get_text(), t2.get_text()))
    return out
