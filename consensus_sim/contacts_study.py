"""
The study of contacts: pass-through against solid contacts, and each avoidance option.

``python -m consensus_sim.contacts_study --out DIR [--runs 200] [--other-runs 30]``

Runs ``consensus-batch study`` (the Monte Carlo study, :mod:`consensus_sim.study`)
on the same random arenas in several variants, each in a directory of its own
under DIR (a rerun resumes them), and writes ``DIR/report.md``: success, time,
time over the lower bound and contacts per run (mean, median, p90; by kind and
by the moving robot's state) side by side.

- ``tune``: the hybrid on held-out arenas (seeds from 1000), avoidance.clearance
  0, 2, 3 with and without laser.rear: where the options were chosen.
- ``tune_margin``: the same held-out arenas with clearance 2 and the rear
  laser, avoidance.margin 0, 0.1 and 0.2 (radii).
- ``tune_turns``: the same held-out arenas with clearance 2 and the rear
  laser, avoidance.other_way and avoidance.turn_guard off and on.
- ``tune_growth``: the same held-out arenas with clearance 2, the rear laser
  and margin 0.1, consensus.backtrack_growth 1 and 2.
- ``tune_commit``: the same held-out arenas with clearance 2, the rear laser
  and margin 0.1, consensus.backtrack_growth 1 and 2, each with
  avoidance.commit_turn off and on (measured with ``--tune-runs 100``).
- ``confirm_commit``: arenas nobody looked at (seeds from 3000, ``--tune-runs``
  per fraction), the set chosen then (clearance 2, the rear laser, margin 0.1,
  back-track growth 2) with avoidance.commit_turn off and on.
- ``hybrid_goal``: the hybrid on the study's arenas, that set with
  avoidance.goal_bound off and on (where the option came from: seed 90 at 5 %).
- ``confirm_goal`` and ``unseen_goal``: the same on the held-out arenas (seeds
  from 1000) and on arenas nobody looked at (seeds from 3000), ``--tune-runs``
  per fraction (measured with 100).
- ``other_goal``: memoryless, history and back-tracking on the first
  ``--other-runs`` of the study's arenas, that set with avoidance.goal_bound
  off and on.
- ``hybrid_pass``, ``hybrid_solid`` and ``hybrid_safe``: the hybrid on the
  study's arenas (seeds 0..runs-1): contacts pass_through (the old rule),
  solid with the paper's literal avoidance, solid with the chosen options.
- ``hybrid_turns``: the hybrid on the study's arenas with clearance 2, the
  rear laser and avoidance.other_way, without and with avoidance.turn_guard.
- ``other_pass``, ``other_solid``, ``other_safe``: memoryless, history and
  back-tracking on the first ``--other-runs`` arenas: pass-through, solid
  literal, solid with the chosen options.

The issue's targets for the hybrid (success not below the pass-through study's
98.0 / 99.5 / 97.0 %, median ratio at most 10 % above its 1.05 / 1.07 / 1.09,
at most 0.05 contacts per run) are checked in the report.  No ROS.
"""

import argparse
import csv
from pathlib import Path
import statistics
import subprocess
import sys
from typing import Dict, List, Optional, Sequence

from consensus_sim.contacts import SAFE_OPTIONS


def _set_argument(field: str, value) -> str:
    text = str(value).lower() if isinstance(value, bool) else '%g' % value
    return '%s=%s' % (field, text)


#: The chosen options (docs/contacts.md), as study --set arguments.
SAFE_SET = tuple(_set_argument(field, value) for field, value in SAFE_OPTIONS)
#: The options chosen before avoidance.goal_bound, which it was tried on top of.
GROWTH_SET = ('avoidance.clearance=2', 'laser.rear=true', 'avoidance.margin=0.1',
              'consensus.backtrack_growth=2')
#: The options the margin and the turn options were tried on top of.
BASE_SET = ('avoidance.clearance=2', 'laser.rear=true')
ZONES = (0.03, 0.05, 0.10)
OTHERS = ('memoryless', 'history', 'backtracking')
HYBRID = 'history_backtrack'
#: The pass-through study of docs/study (200 arenas per fraction) the targets refer to.
TARGET_SUCCESS = {0.03: 0.980, 0.05: 0.995, 0.10: 0.970}
TARGET_RATIO = {0.03: 1.05, 0.05: 1.07, 0.10: 1.09}
TARGET_CONTACTS = 0.05


def _sets(items: Sequence[str]) -> List[str]:
    return [arg for item in items for arg in ('--set', item)]


def stages(runs: int, other_runs: int, tune_runs: int) -> Dict[str, List[str]]:
    """Return each stage's ``consensus-batch study`` arguments (without --out)."""
    held_out = ['--behaviours', HYBRID, '--runs', str(tune_runs), '--seed', '1000']
    base = _sets(BASE_SET)
    margin = ['--set', 'avoidance.margin=0.1']
    growth = _sets(GROWTH_SET)
    goal = ['--set', 'avoidance.goal_bound=false,true']
    return {
        'tune': [*held_out, '--set', 'avoidance.clearance=0,2,3',
                 '--set', 'laser.rear=false,true'],
        'tune_margin': [*held_out, *base, '--set', 'avoidance.margin=0,0.1,0.2'],
        'tune_turns': [*held_out, *base, '--set', 'avoidance.other_way=false,true',
                       '--set', 'avoidance.turn_guard=false,true'],
        'tune_growth': [*held_out, *base, *margin, '--set', 'consensus.backtrack_growth=1,2'],
        'tune_commit': [*held_out, *base, *margin, '--set', 'consensus.backtrack_growth=1,2',
                        '--set', 'avoidance.commit_turn=false,true'],
        'confirm_commit': ['--behaviours', HYBRID, '--runs', str(tune_runs), '--seed', '3000',
                           *growth, '--set', 'avoidance.commit_turn=false,true'],
        'hybrid_goal': ['--behaviours', HYBRID, '--runs', str(runs), *growth, *goal],
        'confirm_goal': [*held_out, *growth, *goal],
        'unseen_goal': ['--behaviours', HYBRID, '--runs', str(tune_runs), '--seed', '3000',
                        *growth, *goal],
        'other_goal': ['--behaviours', ','.join(OTHERS), '--runs', str(other_runs), *growth,
                       *goal],
        'hybrid_pass': ['--behaviours', HYBRID, '--runs', str(runs),
                        '--set', 'arena.contacts=pass_through'],
        'hybrid_solid': ['--behaviours', HYBRID, '--runs', str(runs)],
        'hybrid_safe': ['--behaviours', HYBRID, '--runs', str(runs), *_sets(SAFE_SET)],
        'hybrid_turns': ['--behaviours', HYBRID, '--runs', str(runs), *base,
                         '--set', 'avoidance.other_way=true',
                         '--set', 'avoidance.turn_guard=false,true'],
        'other_pass': ['--behaviours', ','.join(OTHERS), '--runs', str(other_runs),
                       '--set', 'arena.contacts=pass_through'],
        'other_solid': ['--behaviours', ','.join(OTHERS), '--runs', str(other_runs)],
        'other_safe': ['--behaviours', ','.join(OTHERS), '--runs', str(other_runs),
                       *_sets(SAFE_SET)],
    }


def run_stage(name: str, args: Sequence[str], out: Path, jobs: Optional[int],
              steps: Optional[int] = None) -> None:
    """Run (or resume) one stage's study into ``out/name``."""
    cmd = [sys.executable, '-m', 'consensus_sim.cli', 'study', *args, '--out',
           str(out / name), '--quiet', '--no-figures']
    if jobs:
        cmd += ['--jobs', str(jobs)]
    if steps:
        cmd += ['--steps', str(steps)]
    print('[contacts-study] %s: %s' % (name, ' '.join(cmd[2:])), flush=True)
    subprocess.run(cmd, check=True)


# ------------------------------------------------------------------------- reading
def _float(text: str) -> Optional[float]:
    return float(text) if text not in ('', None) else None


def read_rows(path: Path) -> List[Dict[str, str]]:
    """Return the rows of a stage's runs.csv."""
    with open(path / 'runs.csv', newline='') as handle:
        return list(csv.DictReader(handle))


def variant_of(row: Dict[str, str]) -> str:
    """Name a row's variant: contacts rule, clearance, rear laser and the turn options."""
    contacts = row.get('arena.contacts') or 'solid'
    if contacts == 'pass_through':
        return 'pass-through'
    clearance = row.get('avoidance.clearance') or '0'
    rear = (row.get('laser.rear') or 'False') == 'True'
    margin = row.get('avoidance.margin') or '0'
    growth = row.get('consensus.backtrack_growth') or '1'
    other_way = (row.get('avoidance.other_way') or 'False') == 'True'
    turn_guard = (row.get('avoidance.turn_guard') or 'False') == 'True'
    commit = (row.get('avoidance.commit_turn') or 'False') == 'True'
    goal = (row.get('avoidance.goal_bound') or 'False') == 'True'
    parts = []
    if clearance not in ('0', '0.0'):
        parts.append('clearance %s' % clearance)
    if margin not in ('0', '0.0'):
        parts.append('margin %s' % margin)
    for name, on in (('rear laser', rear), ('other way', other_way),
                     ('turn guard', turn_guard), ('committed turn', commit)):
        if on:
            parts.append(name)
    if growth not in ('1', '1.0'):
        parts.append('back-track growth %s' % growth)
    if goal:
        parts.append('goal bound')
    return 'solid, ' + ' + '.join(parts) if parts else 'solid, literal'


def chosen_variant() -> str:
    """Return the variant name of the chosen options (``SAFE_OPTIONS``)."""
    return variant_of({field: str(value) if isinstance(value, bool) else '%g' % value
                       for field, value in SAFE_OPTIONS})


def _quantile(values: Sequence[float], q: float) -> Optional[float]:
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(int(round(q * (len(ordered) - 1))), len(ordered) - 1)]


def summarise(rows: Sequence[Dict[str, str]]) -> Dict[str, object]:
    """Return one group's numbers: success, times, contacts per run by kind and state."""
    ok = [r for r in rows if r['success'] == 'True']
    contacts = [int(r['collisions'] or 0) for r in rows]
    states: Dict[str, int] = {}
    for r in rows:
        for item in filter(None, (r.get('contacts_by_state') or '').split(',')):
            name, count = item.split('=')
            states[name] = states.get(name, 0) + int(count)
    n = len(rows)
    return {
        'runs': n, 'success': len(ok) / n if n else None, 'successes': len(ok),
        'time_median': statistics.median(float(r['time_s']) for r in ok) if ok else None,
        'ratio_median': statistics.median(float(r['time_ratio']) for r in ok
                                          if r['time_ratio']) if ok else None,
        'contacts_mean': sum(contacts) / n if n else None,
        'contacts_median': statistics.median(contacts) if contacts else None,
        'contacts_p90': _quantile(contacts, 0.9),
        'by_kind': {k: sum(int(r.get('contacts_' + k) or 0) for r in rows) / n
                    for k in ('robot', 'obstacle', 'wall')} if n else {},
        'by_state': {k: v / n for k, v in sorted(states.items(), key=lambda kv: -kv[1])},
    }


def grouped(rows: Sequence[Dict[str, str]]) -> Dict[tuple, List[Dict[str, str]]]:
    """Group rows by (behaviour, zones, variant)."""
    out: Dict[tuple, List[Dict[str, str]]] = {}
    for r in rows:
        out.setdefault((r['behaviour'], float(r['zones']), variant_of(r)), []).append(r)
    return out


# ------------------------------------------------------------------------- report
def _pct(x):
    return '-' if x is None else '%.1f%%' % (100.0 * x)


def _num(x, fmt='%.2f'):
    return '-' if x is None else fmt % x


def table(groups: Dict[tuple, List[Dict[str, str]]], behaviours: Sequence[str]) -> List[str]:
    """Return a markdown table of every group of ``behaviours``."""
    lines = ['| behaviour | zones | variant | runs | success | median time [s] | median ratio '
             '| contacts / run: mean | median | p90 | robot | obstacle | wall | by state |',
             '|' + '---|' * 14]
    order = ['pass-through', 'solid, literal', 'solid, rear laser', 'solid, clearance 2',
             'solid, clearance 2 + rear laser', 'solid, clearance 2 + margin 0.1 + rear laser',
             'solid, clearance 2 + margin 0.2 + rear laser', 'solid, clearance 3',
             'solid, clearance 3 + rear laser', 'solid, clearance 2 + rear laser + other way',
             'solid, clearance 2 + rear laser + turn guard',
             'solid, clearance 2 + rear laser + other way + turn guard']
    for b in behaviours:
        for z in ZONES:
            keys = sorted((k for k in groups if k[0] == b and k[1] == z),
                          key=lambda k: order.index(k[2]) if k[2] in order else 99)
            for k in keys:
                s = summarise(groups[k])
                states = ', '.join('%s %.2f' % item for item in list(s['by_state'].items())[:4])
                lines.append('| %s | %d%% | %s | %d | %s | %s | %s | %s | %s | %s | %s | %s | '
                             '%s | %s |' % (
                                 b, round(z * 100), k[2], s['runs'], _pct(s['success']),
                                 _num(s['time_median'], '%.1f'), _num(s['ratio_median'], '%.3f'),
                                 _num(s['contacts_mean'], '%.3f'),
                                 _num(s['contacts_median'], '%g'), _num(s['contacts_p90'], '%g'),
                                 _num(s['by_kind'].get('robot'), '%.3f'),
                                 _num(s['by_kind'].get('obstacle'), '%.3f'),
                                 _num(s['by_kind'].get('wall'), '%.3f'), states or '-'))
    return lines


def targets(groups: Dict[tuple, List[Dict[str, str]]], variant: str) -> List[str]:
    """Return the hybrid's targets against the measured numbers of ``variant``."""
    lines = ['| zones | success (target >= pass-through study) | median ratio (target <= 1.1 x) '
             '| contacts / run (target <= %.2f) | met |' % TARGET_CONTACTS,
             '|---|---|---|---|---|']
    for z in ZONES:
        rows = groups.get((HYBRID, z, variant))
        if not rows:
            continue
        s = summarise(rows)
        met = (s['success'] is not None and s['success'] >= TARGET_SUCCESS[z] - 1e-9 and
               s['ratio_median'] is not None and s['ratio_median'] <= 1.1 * TARGET_RATIO[z] and
               s['contacts_mean'] <= TARGET_CONTACTS)
        lines.append('| %d%% | %s (%s) | %s (%.3f) | %.3f | %s |' % (
            round(z * 100), _pct(s['success']), _pct(TARGET_SUCCESS[z]),
            _num(s['ratio_median'], '%.3f'), 1.1 * TARGET_RATIO[z], s['contacts_mean'],
            'yes' if met else '**no**'))
    return lines


def _arenas(found: Dict[str, List[Dict[str, str]]], names: Sequence[str]) -> str:
    """Return how many arenas (seeds) the largest of the stages ``names`` found ran, or -."""
    return str(max((len({r['seed'] for r in found[name]}) for name in names if name in found),
                   default=0) or '-')


def _unique(rows) -> List[Dict[str, str]]:
    """Return ``rows`` without repeats of a run (the same key in two stages)."""
    seen, out = set(), []
    for r in rows:
        key = r.get('key')
        if key is None or key not in seen:
            seen.add(key)
            out.append(r)
    return out


def report(out: Path, names: Sequence[str]) -> Path:
    """Write ``out/report.md`` from the stages found under ``out``."""
    found = {name: read_rows(out / name) for name in names if (out / name / 'runs.csv').exists()}
    lines = ['# Contacts: pass-through against solid, and the avoidance options', '',
             'Written by `python -m consensus_sim.contacts_study`; every number is from the '
             "runs.csv of a stage's directory.  Contacts are contact events: the start of a "
             'blocked or clipped step, counted the same way under both rules '
             '(docs/contacts.md).', '']
    if 'tune' in found:
        tune = grouped(found['tune'])
        lines += ['## Where the options were chosen: held-out arenas (seeds 1000 on)', '',
                  *table(tune, [HYBRID]), '']
    if 'tune_margin' in found:
        lines += ['## The margin on the held-out arenas', '',
                  *table(grouped(found['tune_margin']), [HYBRID]), '']
    if 'tune_growth' in found:
        lines += ['## The back-track growth on the held-out arenas', '',
                  *table(grouped(found['tune_growth']), [HYBRID]), '']
    if 'tune_commit' in found:
        lines += ["## Rule 1's committed turn on the held-out arenas", '',
                  *table(grouped(found['tune_commit']), [HYBRID]), '']
    if 'confirm_commit' in found:
        lines += ['## The committed turn on arenas nobody looked at (seeds 3000 on)', '',
                  *table(grouped(found['confirm_commit']), [HYBRID]), '']
    if 'confirm_goal' in found:
        lines += ['## The goal bound on the held-out arenas (seeds 1000 on)', '',
                  *table(grouped(found['confirm_goal']), [HYBRID]), '']
    if 'unseen_goal' in found:
        lines += ['## The goal bound on arenas nobody looked at (seeds 3000 on)', '',
                  *table(grouped(found['unseen_goal']), [HYBRID]), '']
    if 'tune_turns' in found:
        lines += ['## The turn options on the held-out arenas', '',
                  *table(grouped(found['tune_turns']), [HYBRID]), '']
    hybrid_stages = ('hybrid_pass', 'hybrid_solid', 'hybrid_safe', 'hybrid_turns',
                     'hybrid_goal')
    other_stages = ('other_pass', 'other_solid', 'other_safe', 'other_goal')
    study = grouped(_unique(r for name in hybrid_stages + other_stages
                            for r in found.get(name, [])))
    if study:
        lines += ["## The study's arenas (seeds from 0)", '',
                  'The hybrid on %s arenas per zone fraction, the other behaviours on %s.'
                  % (_arenas(found, hybrid_stages), _arenas(found, other_stages)), '',
                  *table(study, [HYBRID, *OTHERS]), '',
                  "## The hybrid's targets, with the chosen options", '',
                  *targets(study, chosen_variant()), '']
    path = out / 'report.md'
    path.write_text('\n'.join(lines) + '\n')
    return path


def main(argv=None) -> int:
    """Run the stages asked for (all by default), then write the report."""
    parser = argparse.ArgumentParser(prog='python -m consensus_sim.contacts_study',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', default='out/contacts_study', help='where the stages go')
    parser.add_argument('--runs', type=int, default=200,
                        help="the hybrid's arenas per zone fraction (default: %(default)s)")
    parser.add_argument('--other-runs', type=int, default=30,
                        help="the other behaviours' arenas (default: %(default)s)")
    parser.add_argument('--tune-runs', type=int, default=20,
                        help='held-out arenas of the tuning stage (default: %(default)s)')
    parser.add_argument('--stages', default=','.join(stages(1, 1, 1)),
                        help='stages to run, comma-separated (default: all)')
    parser.add_argument('--jobs', type=int, default=None, help='worker processes per stage')
    parser.add_argument('--steps', type=int, default=None,
                        help="steps of a run at most (default: the arenas' 2500)")
    parser.add_argument('--report-only', action='store_true', help='only write the report')
    options = parser.parse_args(argv)
    out = Path(options.out)
    out.mkdir(parents=True, exist_ok=True)
    all_stages = stages(options.runs, options.other_runs, options.tune_runs)
    chosen = [s for s in options.stages.split(',') if s]
    unknown = [s for s in chosen if s not in all_stages]
    if unknown:
        parser.error('unknown stage(s) %s; expected %s'
                     % (', '.join(unknown), ', '.join(all_stages)))
    if not options.report_only:
        for name in chosen:
            run_stage(name, all_stages[name], out, options.jobs, options.steps)
    print('wrote %s' % report(out, list(all_stages)))
    return 0


__all__ = ['chosen_variant', 'main', 'report', 'stages', 'summarise', 'variant_of']


if __name__ == '__main__':
    sys.exit(main())
