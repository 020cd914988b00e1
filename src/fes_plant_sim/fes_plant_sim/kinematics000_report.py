"""
Command: print paper 000's kinematics table for P3 (JSON or CSV) and draw its Figures 4-7.

Usage: ``./fes run fes_plant_sim paper000_kinematics [--format json|csv] [--figures DIR]``.
"""

import argparse
import csv
import json
import pathlib
import sys
from typing import List, Optional

from fes_plant_sim import kinematics000 as k

FIGURES = (('knee', 4, 'Knee joint locus'), ('hip', 5, 'Hip joint locus'),
           ('neck', 6, 'Neck joint locus'), ('head', 7, 'Head locus'))


def draw_figures(rows: List[dict], directory: pathlib.Path) -> List[pathlib.Path]:
    """Draw the loci of Figures 4-7 (one PNG each, the chain drawn faintly) into ``directory``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for point, number, title in FIGURES:
        fig, ax = plt.subplots(figsize=(5.0, 5.0))
        for row in rows:
            xs = [0.0] + [row[f'{p}_x_cm'] for p in k.POINTS]
            ys = [0.0] + [row[f'{p}_y_cm'] for p in k.POINTS]
            ax.plot(xs, ys, color='0.8', linewidth=1.0)
        xs = [row[f'{point}_x_cm'] for row in rows]
        ys = [row[f'{point}_y_cm'] for row in rows]
        ax.plot(xs, ys, 'o-', color='tab:blue')
        for row, x, y in zip(rows, xs, ys):
            ax.annotate(str(row['configuration']), (x, y), textcoords='offset points',
                        xytext=(5, 5))
        ax.set_title(f'Figure {number}. {title} in the fixed frame (P3)')
        ax.set_xlabel('x (cm)')
        ax.set_ylabel('y (cm)')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, linewidth=0.3)
        path = directory / f'paper000_fig{number}_{point}_locus.png'
        fig.savefig(path, dpi=110, bbox_inches='tight')
        plt.close(fig)
        written.append(path)
    return written


def main(argv: Optional[List[str]] = None) -> int:
    """Print the table and optionally draw the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--format', choices=('json', 'csv'), default='json')
    parser.add_argument('--figures', type=pathlib.Path, default=None,
                        help='directory for the PNG figures (e.g. docs/plant)')
    args = parser.parse_args(argv)
    rows = k.table()
    if args.format == 'json':
        json.dump({'subject': 'P3 (paper 000 Table 1)', 'height_cm': k.P3_HEIGHT_CM,
                   'units': 'cm, deg', 'rows': rows}, sys.stdout, indent=2)
        sys.stdout.write('\n')
    else:
        writer = csv.DictWriter(sys.stdout, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    if args.figures is not None:
        for path in draw_figures(rows, args.figures):
            print(f'wrote {path}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
