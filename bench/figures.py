"""What the bench scripts' pictures share: axes of greedy returns, written atomically."""

from __future__ import annotations

from pathlib import Path

from sweeper.reports.plots import pyplot, save_figure

plt = pyplot()  # what the scripts draw with


def finish_returns(figure: plt.Figure, axis: plt.Axes, out: Path, *, xlabel: str, title: str,
                   legend: str) -> None:  # fmt: skip
    """An axis of greedy mean returns (cut at -300, below which nothing is read), its
    grid, legend at ``legend`` and title; then the figure written to ``out``."""
    axis.set_xlabel(xlabel)
    axis.set_ylabel("greedy mean return")
    axis.set_ylim(bottom=max(axis.get_ylim()[0], -300))
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8, loc=legend)
    axis.set_title(title)
    write(figure, out)


def write(figure: plt.Figure, out: Path) -> None:
    """Lay the figure out, write it atomically to ``out`` and say where."""
    figure.tight_layout()
    save_figure(figure, out)
    print(f"\nwritten to {out}")
