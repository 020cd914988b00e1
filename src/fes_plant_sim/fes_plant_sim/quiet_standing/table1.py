"""
Reproduce paper 003's Table I: which six active DOF give a full-rank passive Jacobian.

Paper 003 section III: ankle inversion/eversion and hip rotation (q1, q6, p1, p6) are passive,
so six of the remaining eight DOF (ankle D/P, knee F/E, hip A/A, hip F/E of legs A and B) are
active: C(8, 6) = 28 cases. The test postures come from forward simulations of the model
perturbed in the antero-posterior (A/P), medio-lateral (M/L) and diagonal (D/L) directions
"with gravity compensation" so that it does not fall. Here gravity is compensated by joint
torques ``N_t(q)`` on all twelve DOF (the paper applies it "to the HAT COM" without saying how
the legs are held up) with light joint damping, and the push is a force at the HAT COM
(``PUSH_N`` for ``PUSH_S``). A case is full rank when J_p has rank 6 at every posture sampled in
all three runs and at the upright equilibrium (``nakamura.RANK_RTOL``).

Run ``python -m fes_plant_sim.quiet_standing.table1`` for the table in the paper's layout.
"""

import argparse
from dataclasses import dataclass
import itertools
import math
import sys
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from fes_plant_sim.quiet_standing import nakamura
from fes_plant_sim.quiet_standing.closed_chain import (ChainParameters, ClosedChain,
                                                       gravity_torque, pulse, Trace)
from fes_plant_sim.quiet_standing.model import QuietStandingModel
import numpy as np

# Table I's columns, in its order: (kind, leg) with leg A = left, leg B = right.
COLUMNS: Tuple[Tuple[str, str], ...] = (
    ('ankle', 'left'), ('ankle', 'right'), ('knee', 'left'), ('knee', 'right'),
    ('hip_abduction', 'left'), ('hip_abduction', 'right'), ('hip', 'left'), ('hip', 'right'))
COLUMN_NAMES: Tuple[str, ...] = tuple(f'{kind}_{leg}' for kind, leg in COLUMNS)
ALWAYS_PASSIVE: Tuple[str, ...] = ('ankle_inversion_left', 'hip_rotation_left',
                                   'ankle_inversion_right', 'hip_rotation_right')

# Paper 003 Table I (diamonds = active DOF), cases I to VI, in COLUMN_NAMES order.
PAPER_TABLE_I: Dict[str, Tuple[str, ...]] = {
    'I': ('ankle_right', 'knee_left', 'knee_right', 'hip_abduction_right', 'hip_left',
          'hip_right'),
    'II': ('ankle_left', 'knee_left', 'knee_right', 'hip_abduction_right', 'hip_left',
           'hip_right'),
    'III': ('ankle_left', 'ankle_right', 'knee_right', 'hip_abduction_right', 'hip_left',
            'hip_right'),
    'IV': ('ankle_left', 'ankle_right', 'knee_left', 'hip_abduction_right', 'hip_left',
           'hip_right'),
    'V': ('ankle_left', 'ankle_right', 'knee_left', 'knee_right', 'hip_abduction_left',
          'hip_left'),
    'VI': ('ankle_left', 'ankle_right', 'knee_left', 'knee_right', 'hip_abduction_right',
           'hip_left'),
}

# Test-posture runs (choices; paper 003 gives no magnitudes): a 50 N push at the HAT COM for
# 0.5 s, joint damping 50 Nm s/rad, 2 s, a posture every 50 ms.
PUSH_N = 50.0
PUSH_S = 0.5
DAMPING_NM_S_RAD = 50.0
DURATION_S = 2.0
DT_S = 1e-3
SAMPLE_EVERY = 50
_DIAGONAL = 1.0 / math.sqrt(2.0)
DIRECTIONS: Dict[str, Tuple[float, float, float]] = {
    'A/P': (-1.0, 0.0, 0.0),            # backwards, as section V's push
    'M/L': (0.0, 1.0, 0.0),             # to the left
    'D/L': (-_DIAGONAL, _DIAGONAL, 0.0),  # backwards and to the left
}


@dataclass(frozen=True)
class CaseResult:
    """The rank analysis of one set of six active DOF."""

    active: Tuple[str, ...]
    min_rank: Dict[str, int]
    min_ratio: Dict[str, float]
    upright_rank: int

    @property
    def full_rank(self) -> bool:
        """Return whether J_p had rank 6 at every test posture, the upright one included."""
        return self.upright_rank == 6 and all(r == 6 for r in self.min_rank.values())


def candidate_sets() -> List[Tuple[str, ...]]:
    """Return the 28 sets of six active DOF (in COLUMN_NAMES order)."""
    return [tuple(c) for c in itertools.combinations(COLUMN_NAMES, 6)]


def perturbed_postures(chain: ClosedChain,
                       directions: Optional[Mapping[str, Sequence[float]]] = None,
                       push_n: float = PUSH_N) -> Dict[str, Trace]:
    """Return the perturbed, gravity-compensated runs whose samples are the test postures."""
    pushes: Mapping[str, Sequence[float]] = DIRECTIONS if directions is None else directions

    def law(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return gravity_torque(chain, q) - DAMPING_NM_S_RAD * v

    runs = {}
    for label, direction in pushes.items():
        wrench = np.concatenate([push_n * np.asarray(direction, dtype=float), np.zeros(3)])
        runs[label] = chain.simulate(law, DURATION_S, DT_S, wrench=pulse(wrench, 0.0, PUSH_S),
                                     record_every=SAMPLE_EVERY)
    return runs


def analyse(chain: ClosedChain, active: Sequence[str], runs: Dict[str, Trace],
            rtol: float = nakamura.RANK_RTOL) -> CaseResult:
    """Return the minimum rank and sigma_min/sigma_max ratio of J_p over each run's postures."""
    which = nakamura.split(chain, active)

    def sigma(q: np.ndarray) -> np.ndarray:
        jacobian = nakamura.passive_jacobian(chain, q, which)
        return nakamura.scaled_singular_values(chain, jacobian)

    ranks, ratios = {}, {}
    for label, run in runs.items():
        # The first sample is the upright start, reported on its own.
        sigmas = [sigma(q) for q in run.q[1:]]
        ranks[label] = min(nakamura.numerical_rank(s, rtol) for s in sigmas)
        ratios[label] = min(float(s[-1] / s[0]) for s in sigmas)
    upright = nakamura.numerical_rank(sigma(chain.standing.q_upright), rtol)
    return CaseResult(tuple(active), ranks, ratios, upright)


def reproduce(chain: Optional[ClosedChain] = None) -> Tuple[List[CaseResult], Dict[str, Trace]]:
    """Run the three perturbations and analyse all 28 cases."""
    chain = ClosedChain(QuietStandingModel(), ChainParameters()) if chain is None else chain
    runs = perturbed_postures(chain)
    return [analyse(chain, case, runs) for case in candidate_sets()], runs


def mirror(active: Sequence[str]) -> Tuple[str, ...]:
    """Return a set of DOF with legs A (left) and B (right) swapped."""
    swap = {'left': 'right', 'right': 'left'}
    return tuple(f'{name.rsplit("_", 1)[0]}_{swap[name.rsplit("_", 1)[1]]}' for name in active)


def _cells(values: Sequence[str]) -> str:
    """Return eight 5-wide cells, two per joint group, groups two spaces apart."""
    groups = [' '.join(f'{v:^5}' for v in values[i:i + 2]) for i in range(0, 8, 2)]
    return '  '.join(groups)


def format_table(results: Sequence[CaseResult]) -> str:
    """
    Return the full-rank cases in Table I's layout, then the rank-deficient ones.

    Paper cases keep the paper's numeral; a full-rank set the paper does not list is labelled
    'mirror N' when it is case N with legs A and B swapped, 'extra' otherwise.
    Each direction's column is the minimum rank of J_p over the perturbed postures, with the
    smallest sigma_min / sigma_max ratio; 'upright' is the rank at the equilibrium itself.
    """
    paper_by_set = {frozenset(v): k for k, v in PAPER_TABLE_I.items()}
    directions = list(next(iter(results)).min_rank) if results else list(DIRECTIONS)
    stats = '  '.join(f'{d:^13}' for d in directions) + '  upright'
    lines = [
        'Table I reproduction (paper 003): six active DOF (diamonds), ankle inversion/eversion'
        ' and hip rotation passive',
        ' ' * 10 + _cells(['Ankle', 'D/P', 'Knee', 'F/E', 'Hip', 'A/A', 'Hip', 'F/E'])
        + ' | min rank of J_p (min sigma ratio)',
        ' ' * 10 + _cells(['Leg A', 'Leg B'] * 4) + ' | ' + stats,
    ]

    def row(label: str, result: CaseResult) -> str:
        marks = ['◆' if name in result.active else '' for name in COLUMN_NAMES]
        ranks = '  '.join(f'{result.min_rank[d]} ({result.min_ratio[d]:7.1e})'
                          for d in directions)
        return f'{label:<10}{_cells(marks)} | {ranks}  {result.upright_rank:^7}'

    full = [r for r in results if r.full_rank]
    deficient = [r for r in results if not r.full_rank]
    order = list(PAPER_TABLE_I)
    in_paper = sorted((r for r in full if frozenset(r.active) in paper_by_set),
                      key=lambda r: order.index(paper_by_set[frozenset(r.active)]))
    extra = [r for r in full if frozenset(r.active) not in paper_by_set]
    for result in in_paper:
        lines.append(row('case ' + paper_by_set[frozenset(result.active)], result))
    mirrors = {frozenset(mirror(v)): k for k, v in PAPER_TABLE_I.items()}
    for result in extra:
        case = mirrors.get(frozenset(result.active))
        lines.append(row('extra' if case is None else f'mirror {case}', result))
    lines.append(f"-- {len(full)} full-rank sets ({len(in_paper)} of the paper's 6, "
                 f'{len(extra)} it does not list); {len(deficient)} rank-deficient sets:')
    for result in deficient:
        lines.append(row('singular', result))
    missing = [k for k, v in PAPER_TABLE_I.items()
               if frozenset(v) not in {frozenset(r.active) for r in full}]
    lines.append('paper cases not reproduced as full rank: ' + (', '.join(missing) or 'none'))
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Print the Table I reproduction."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.parse_args(argv)
    results, runs = reproduce()
    print(format_table(results))
    for label, run in runs.items():
        peak = np.degrees(np.abs(run.q).max())
        print(f'{label} test postures: {len(run.t)} samples over {run.t[-1]:.1f} s, '
              f'largest joint excursion {peak:.1f} deg, '
              f'right-foot drift {1e3 * run.foot_position_error_m.max():.2e} mm')
    return 0


if __name__ == '__main__':
    sys.exit(main())
