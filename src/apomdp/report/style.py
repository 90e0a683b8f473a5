"""The figures' style and drawing helpers: colours, bands, legends, the figure and its PNG.

The paper's dark blue and cyan for one condition, a colour-blind-safe palette (Okabe-Ito) for
several, what every band is called, where a legend goes (:data:`Placement`), and a mean line over
its shaded band. Matplotlib (optional extra ``apomdp[report]``) is imported lazily and used
through its object-oriented API with the Agg canvas, so no global backend state is touched.
"""

from __future__ import annotations

import contextlib
import io
import textwrap
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from apomdp.errors import MissingExtraError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FloatArray = NDArray[np.float64]

MEAN_COLOR = "#00008b"  # the paper's dark blue
BAND_COLOR = "#00e5ee"  # its cyan
ENTROPY_BAND = "#9ff3f7"  # "lighter background"
#: Colours of the members of a comparison: Okabe and Ito's colour-blind-safe palette (without
#: its yellow, unreadable on white), then a grey and a brown.
PALETTE = (
    "#0072b2",  # blue
    "#d55e00",  # vermillion
    "#009e73",  # bluish green
    "#e69f00",  # orange
    "#cc79a7",  # reddish purple
    "#56b4e9",  # sky blue
    "#000000",  # black
    "#7f7f7f",  # grey
    "#8c564b",  # brown
)
#: The regret curves' colours (the oracle's zero line is dashed grey); line styles change when
#: the colours run out.
WIDE_PALETTE = PALETTE
LINE_STYLES = ("-", "--", ":", "-.")
#: The percentiles of the entropy band (H(T) is bounded below by 0 and above by log2 S).
ENTROPY_PERCENTILES = (10, 90)
ENTROPY_BAND_LABEL = "10th–90th percentile"
REWARD_BAND_LABEL = "μ ± 2σ"
#: More members than this: the legend goes beside the panel instead of inside it.
INSIDE_LEGEND = 4
#: A comparison with more members than this draws mean lines without bands.
BANDED = 3
#: Width in pixels of a panel of a 7.5-inch figure (see ``_new_figure``).
AXES_PX = (7.28 - 0.82) * 100


def _mpl() -> tuple[Any, Any]:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise MissingExtraError("matplotlib", "report", "drawing figures") from None
    return Figure, FigureCanvasAgg


@contextlib.contextmanager
def literal_text(fig: Figure) -> Iterator[None]:
    """Save ``fig`` inside this: every text shows as written, without mathtext, so that a
    ``$`` in a scenario, grid or condition name is a dollar sign, not a formula that fails to
    parse and breaks the figure (none of the package's own labels uses mathtext). Texts made
    while drawing (tick labels) take the setting too."""
    import matplotlib
    from matplotlib.text import Text

    for text in fig.findobj(Text):
        text.set_parse_math(False)
    with matplotlib.rc_context({"text.parse_math": False}):
        yield


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    with literal_text(fig):
        fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    return buf.getvalue()


def _new_figure(title: str, legend_beside: bool = False) -> tuple[Figure, list[Axes]]:
    """Three stacked panels; wider, with room on the right, when the legends go beside them."""
    figure_cls, canvas_cls = _mpl()
    width = 10.0 if legend_beside else 7.5
    fig = figure_cls(figsize=(width, 9.0))
    canvas_cls(fig)
    axes = list(fig.subplots(3, 1))
    lines = _wrap(title)
    # fixed margins: several times faster than a constrained layout
    fig.subplots_adjust(
        left=0.82 / width,
        right=(7.3 if legend_beside else 7.28) / width,
        top=0.93 - 0.02 * (lines.count("\n")),
        bottom=0.06,
        hspace=0.45,
    )
    fig.suptitle(lines, fontsize=11)
    return fig, axes


def _wrap(title: str, width: int = 78) -> str:
    """A title on at most three lines."""
    return "\n".join(textwrap.wrap(title, width, max_lines=3, placeholder=" …")) or title


def _style(ax: Axes, title: str, xlabel: str, ylabel: str) -> None:
    ax.set_title(title, fontsize=10, loc="left")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3, linewidth=0.6)


#: Where a panel's legend goes: in the panel (where it covers the fewest points), in one row
#: above the panel's right side (beside its title), or beside the panel on the right.
Placement = Literal["inside", "above", "beside"]


def _legend(ax: Axes, where: Placement, extra: Sequence[Any] = ()) -> None:
    """The panel's legend: its artists' labels, then ``extra`` handles."""
    handles, labels = ax.get_legend_handles_labels()
    handles = [*handles, *extra]
    labels = [*labels, *(h.get_label() for h in extra)]
    if where == "beside":
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                  borderaxespad=0.0, frameon=False)  # fmt: skip
    elif where == "above":
        ax.legend(handles, labels, loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8,
                  ncol=len(handles), frameon=False, borderaxespad=0.15, handlelength=1.6,
                  columnspacing=1.0, handletextpad=0.5)  # fmt: skip
    else:
        ax.legend(handles, labels, loc="best", fontsize=8, framealpha=0.9)


def _fits_above(title: str, labels: Sequence[str], axes_px: float) -> bool:
    """Whether a panel title and a one-row legend of ``labels`` fit side by side above a panel
    ``axes_px`` pixels wide (estimated from character counts at the fonts used)."""
    legend = sum(5.6 * len(label) + 34.0 for label in labels)
    return 7.2 * len(title) + legend + 24.0 <= axes_px


def _band_key(label: str) -> Any:
    """A grey legend entry saying what the shaded bands are."""
    from matplotlib.patches import Patch

    return Patch(facecolor="#d9d9d9", edgecolor="#8c8c8c", linewidth=0.7, label=f"band: {label}")


def _mean_band(
    ax: Axes,
    x: NDArray[Any],
    mean: FloatArray,
    low: FloatArray,
    high: FloatArray,
    *,
    color: str,
    band_color: str,
    band_alpha: float,
    width: float,
    label: str,
    band_label: str | None = None,
    linestyle: str = "-",
    edges: bool = False,
) -> None:
    """A mean line over a shaded band (drawn first, so the line stays on top); ``edges`` also
    outlines the band with thin lines of the line's colour (bands that overlap stay apart)."""
    ax.fill_between(x, low, high, color=band_color, alpha=band_alpha, linewidth=0, label=band_label)
    if edges:
        for y in (low, high):
            ax.plot(x, y, color=color, linewidth=0.7, alpha=0.6, linestyle=(0, (3, 2)))
    ax.plot(x, mean, color=color, linestyle=linestyle, linewidth=width, label=label)


def _same_as(names: Sequence[str], curves: Sequence[tuple[FloatArray, ...]]) -> list[str]:
    """``names``, each followed by ``(same as <earlier name>)`` when its curves equal those of
    an earlier member (e.g. QMDP and SARSOP on a fully observed user)."""
    out = []
    for k, name in enumerate(names):
        twin = next(
            (
                names[j]
                for j in range(k)
                if all(np.array_equal(u, v) for u, v in zip(curves[j], curves[k], strict=True))
            ),
            None,
        )
        out.append(name if twin is None else f"{name} (same as {twin})")
    return out
