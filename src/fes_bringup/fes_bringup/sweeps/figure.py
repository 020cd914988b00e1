"""The sweep figure: the outcome of every candidate against each searched parameter."""

import math
import pathlib
from typing import Mapping, Optional, Sequence

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402,I202 (after choosing the non-interactive backend)


def plot_sweep(rows: Sequence[Mapping[str, object]], keys: Sequence[str], outcome: str,
               path: pathlib.Path, title: str, baseline: Optional[int] = None,
               best: Optional[int] = None, ylabel: str = '',
               re_extension_deg: float = 0.0) -> pathlib.Path:
    """
    Plot ``outcome`` of each row (one per candidate) against each of ``keys``; save ``path``.

    Rows with ``feasible`` true are filled dots, the others open red circles; the row numbered
    ``baseline`` is a black square (and a dashed line at its outcome), ``best`` a green star.
    """
    columns = min(3, len(keys))
    lines = math.ceil(len(keys) / columns)
    fig, axes = plt.subplots(lines, columns, figsize=(4.2 * columns, 3.4 * lines),
                             squeeze=False, sharey=True)
    scored = [row for row in rows if _finite(row.get(outcome))]
    by_number = {row['number']: row for row in scored}
    for axis, key in zip(axes.flat, keys):
        for feasible, style in (
                (True, {'color': 'tab:blue', 'marker': 'o', 'linestyle': 'none',
                        'markersize': 4, 'label': 'every trial seated, re-extension '
                        f'<= {re_extension_deg:g} deg'}),
                (False, {'markerfacecolor': 'none', 'markeredgecolor': 'tab:red',
                         'marker': 'o', 'linestyle': 'none', 'markersize': 4,
                         'label': 'a trial failed'})):
            chosen = [row for row in scored if bool(row['feasible']) == feasible]
            axis.plot([row[key] for row in chosen], [row[outcome] for row in chosen], **style)
        if baseline in by_number:
            row = by_number[baseline]
            axis.plot([row[key]], [row[outcome]], 's', color='black', markersize=7,
                      label="paper 002's values")
            axis.axhline(row[outcome], color='black', linestyle='--', linewidth=0.8)
        if best in by_number:
            row = by_number[best]
            axis.plot([row[key]], [row[outcome]], '*', color='tab:green', markersize=13,
                      label='best')
        axis.set_xlabel(key)
        axis.grid(alpha=0.3)
    for axis in list(axes.flat)[len(keys):]:
        axis.set_visible(False)
    for axis in axes[:, 0]:
        axis.set_ylabel(ylabel or outcome)
    axes.flat[0].legend(fontsize=7, loc='best')
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _finite(value: object) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)
