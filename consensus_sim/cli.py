"""
``consensus-batch``: the headless batch simulator on the command line.

Subcommands:

``run SCENARIO``
    Simulate one scenario, print the outcome, and with ``--out`` write
    figures, trajectory.csv and summary.json.
``reproduce``
    Run every cell of the paper's Table 1 and write table1.md, table1.csv
    and each cell's figures.
``list``
    List the scenarios shipped with the package.
``validate FILE...``
    Check scenario files; exit status 2 on the first invalid one.
``generate``
    Write random arenas (seeded scenario files) for ``run`` or a study.
``study``
    Run behaviours on the same random arenas (a Monte Carlo study) and write
    its report; resumable.
``analyse BAG``
    The outcome and figures of a run from a rosbag2 bag of its topics.

Exit status: 0 on success, 2 for bad input (an invalid scenario, a bad
option), 1 for anything else.
"""

import argparse
from dataclasses import replace
import os
from pathlib import Path
import sys
import time
from typing import List, Optional

from consensus_agent.behaviours import BEHAVIOURS
from consensus_agent.scenario_loader import (describe, list_scenarios, load_scenario,
                                             ScenarioError)
from consensus_sim.paths import PATHS, simulate_auto, VECTORISED_FROM

EXIT_BAD_INPUT = 2


def _int_at_least(minimum: int):
    """Return an argparse type for whole numbers of at least ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'expected a whole number, got {text!r}')
        if value < minimum:
            raise argparse.ArgumentTypeError(f'expected a number >= {minimum}, got {value}')
        return value
    return parse


_positive_int = _int_at_least(1)
_non_negative_int = _int_at_least(0)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``consensus-batch``."""
    parser = argparse.ArgumentParser(
        prog='consensus-batch',
        description='Headless batch simulator of consensus with back-tracking and history '
                    'following (no ROS needed). Scenarios are YAML files or the names of '
                    'the shipped ones (see "consensus-batch list").')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)

    run = sub.add_parser('run', help='simulate one scenario and print its outcome',
                         description='Simulate one scenario and print its outcome.')
    run.add_argument('scenario', metavar='SCENARIO',
                     help='scenario file, or the name of a shipped one (e.g. case_b_3pct)')
    run.add_argument('--behaviour', '-b', choices=BEHAVIOURS,
                     help="the agents' behaviour (default: the scenario's run.behaviour)")
    run.add_argument('--seed', type=_non_negative_int,
                     help="random seed (default: the scenario's run.seed)")
    run.add_argument('--steps', type=_positive_int,
                     help="steps to simulate at most (default: the scenario's "
                          'consensus.step_max)')
    run.add_argument('--out', type=Path, metavar='DIR',
                     help='write trajectories.png, distance.png, trajectory.csv and '
                          'summary.json into DIR')
    run.add_argument('--no-lasers', action='store_true',
                     help='run without laser scans, hence without obstacle avoidance')
    run.add_argument('--full', action='store_true',
                     help='run all steps even after the robots have settled for good')
    run.add_argument('--path', choices=PATHS, default='auto',
                     help='the simulator: agents (one agent at a time: every behaviour and '
                          'option), vectorised (all agents as arrays: the same results, faster '
                          'from a dozen robots on, not every option), or auto (vectorised '
                          'where it applies, from %d robots on; the default)' % VECTORISED_FROM)
    run.add_argument('--safe', action='store_true',
                     help='with the options of ours for solid robots: no touching, '
                          'back-tracks that grow while cut off, and rules 2-4 that look '
                          'no farther than the goal (docs/contacts.md)')
    run.add_argument('--contacts', choices=('solid', 'pass_through'),
                     help="contact rule (default: the scenario's arena.contacts, solid "
                          'unless set): solid bodies stop at contact; pass_through, the old '
                          'rule, lets robots overlap')
    run.add_argument('--bag', type=Path, metavar='DIR',
                     help='write the run as a rosbag2 bag (MCAP) into DIR, which must not '
                          'exist: the topics of a live run (needs the extra "bag")')
    run.add_argument('--live', action='store_true',
                     help='serve the run live for Foxglove on a WebSocket, stepping at '
                          '--real-time-factor (needs the extra "live")')
    run.add_argument('--real-time-factor', type=_non_negative_float, default=1.0,
                     metavar='R', help='with --live: sim seconds per wall second (0: as '
                                       'fast as it runs; default: %(default)s)')
    run.add_argument('--live-host', default='127.0.0.1', metavar='ADDRESS',
                     help='with --live: the address to bind (default: %(default)s, this '
                          'machine only; the protocol has no authentication)')
    run.add_argument('--live-port', type=_non_negative_int, default=8765, metavar='PORT',
                     help='with --live: the port (0: any free one; default: %(default)s)')
    run.add_argument('--live-wait', type=_non_negative_float, default=30.0, metavar='S',
                     help='with --live: wait up to S s for a viewer before the first step '
                          '(default: %(default)s)')
    run.add_argument('--live-linger', type=_non_negative_float, default=30.0, metavar='S',
                     help='with --live: keep serving the end of the run for S s '
                          '(default: %(default)s; Ctrl-C ends it)')

    rep = sub.add_parser('reproduce', help="run the paper's Table 1",
                         description="Run every cell of the paper's Table 1 (cases A, B, C "
                                     'x 3%% and 5%% zones x memoryless, peer, backtracking, '
                                     "history) and compare with the paper's times.")
    rep.add_argument('--out', type=Path, default=Path('out/table1'), metavar='DIR',
                     help='where to write table1.md, table1.csv, table1.png and the '
                          'figures of every cell (default: %(default)s)')
    rep.add_argument('--jobs', '-j', type=_positive_int, default=os.cpu_count() or 1,
                     help='worker processes (default: the number of cores, %(default)s)')
    rep.add_argument('--steps', type=_positive_int,
                     help="override every cell's step_max")
    rep.add_argument('--no-figures', action='store_true',
                     help='skip the per-cell figures (faster)')
    rep.add_argument('--safe', action='store_true',
                     help='with the options of ours for solid robots: no touching, '
                          'back-tracks that grow while cut off, and rules 2-4 that look '
                          'no farther than the goal (docs/contacts.md); '
                          "without, the paper's literal avoidance and back-tracking")

    sub.add_parser('list', help='list the shipped scenarios',
                   description='List the scenarios shipped with the package.')

    val = sub.add_parser('validate', help='check scenario files',
                         description='Load and check scenario files; print a summary of '
                                     'each valid one.')
    val.add_argument('files', nargs='+', metavar='FILE', help='scenario files or names')
    _add_generate(sub)
    _add_study(sub)
    _add_analyse(sub)
    return parser


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}')
    if not value >= 0.0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'expected a finite number >= 0, got {text!r}')
    return value


def _add_analyse(sub) -> None:
    an = sub.add_parser('analyse', help="a run's outcome and figures from a bag",
                        description='Compute the outcome of a run (consensus and its time, '
                                    'back-tracks, time cut off, contacts where ground truth '
                                    'exists) from a rosbag2 bag of its topics, a simulated '
                                    "run's or real robots' (ros2 bag record of /clock, and "
                                    'per robot odom, cmd_vel, consensus/pose and '
                                    'consensus/status), and with --out write the figures, '
                                    'trajectory.csv and summary.json of a run. Needs the '
                                    'extra "bag".')
    an.add_argument('bag', type=Path, metavar='BAG', help='the bag directory')
    an.add_argument('--scenario', metavar='SCENARIO',
                    help='the scenario of the run (default: the one the bag names)')
    an.add_argument('--out', type=Path, metavar='DIR',
                    help='write trajectories.png, distance.png, trajectory.csv and '
                         'summary.json into DIR')
    an.add_argument('--pose-source', choices=('broadcast', 'odom'), default='broadcast',
                    help="where map-frame poses come from: the agents' broadcasts "
                         '(consensus/pose, default) or odometry already in map (the '
                         "simulator's)")


def _fractions(text: str) -> List[float]:
    try:
        values = [float(part) for part in text.split(',') if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected fractions such as 0.03,0.05, got {text!r}')
    if not values or any(not 0.0 < v <= 0.5 for v in values):
        raise argparse.ArgumentTypeError(f'expected fractions in (0, 0.5], got {text!r}')
    return values


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a fraction such as 0.05, got {text!r}')
    if not 0.0 <= value <= 0.5:
        raise argparse.ArgumentTypeError(f'expected a fraction in [0, 0.5], got {value}')
    return value


def _behaviour_list(text: str) -> List[str]:
    names = [part.strip() for part in text.split(',') if part.strip()]
    unknown = [n for n in names if n not in BEHAVIOURS]
    if not names or unknown:
        raise argparse.ArgumentTypeError(f'expected a comma-separated list of '
                                         f'{", ".join(BEHAVIOURS)}, got {text!r}')
    return names


def _add_arena_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--obstacles', type=_non_negative_int, default=2,
                        help='random box obstacles per arena (default: %(default)s)')
    parser.add_argument('--adjacency', choices=('a1', 'random'), default='a1',
                        help="the paper's A1, or a random strongly connected graph "
                             '(default: %(default)s)')


def _add_generate(sub) -> None:
    gen = sub.add_parser('generate', help='write random arenas as scenario files',
                         description='Write seeded random arenas of the paper (config/'
                                     'paper_defaults.yaml: random starts, no-comm zones on '
                                     'the given fraction of the interior, box obstacles) as '
                                     'scenario files; "consensus-batch run FILE" runs one.')
    gen.add_argument('--seed', type=_non_negative_int, default=0,
                     help='seed of the first arena (default: %(default)s)')
    gen.add_argument('--count', type=_positive_int, default=1,
                     help='arenas to write, seeds SEED, SEED+1, ... (default: %(default)s)')
    gen.add_argument('--zones', type=_fraction, default=0.05,
                     help='fraction of the interior covered by no-comm zones '
                          '(default: %(default)s)')
    _add_arena_options(gen)
    gen.add_argument('--steps', type=_positive_int, default=2500,
                     help='consensus.step_max of the arenas (default: %(default)s)')
    gen.add_argument('--out', type=Path, default=Path('.'), metavar='DIR',
                     help='where to write arena_s<SEED>_z<BP>.yaml (default: %(default)s)')
    gen.add_argument('--robots', type=_int_at_least(2), default=None, metavar='N',
                     help="instead of the paper's six robots, a large arena of N robots "
                          '(consensus_sim.large: area scaled with N, each robot hearing its '
                          '4 nearest and its 2 neighbours on a tour through all; --adjacency '
                          'does not apply), written as large_<N>_s<SEED>_z<BP>.yaml')


def _add_study(sub) -> None:
    from consensus_sim.engines import SCHEDULER_ENV
    from consensus_sim.study import DEFAULT_BEHAVIOURS, DEFAULT_RUNS, DEFAULT_ZONES
    from consensus_sim.sweep import parse_robots, parse_set, SweepError

    def sweep_type(parse):
        def convert(text: str):
            try:
                return parse(text)
            except SweepError as err:
                text = str(err).removeprefix('--set ').removeprefix('--robots: ')
                raise argparse.ArgumentTypeError(text) from None
        return convert

    st = sub.add_parser('study', help='a Monte Carlo study on random arenas',
                        description='Run every behaviour on the same random arenas at each '
                                    'zone fraction (and each combination of a sweep) over a '
                                    'local process pool or a Dask cluster, and write '
                                    'report.md, runs.csv, summary.csv and figures into DIR. '
                                    'Finished runs are appended to DIR/runs.jsonl as they '
                                    'end, keyed by their resolved scenario, behaviour, seed '
                                    'and code version; a rerun with the same DIR skips them.')
    st.add_argument('--runs', type=_positive_int, default=DEFAULT_RUNS,
                    help='arenas per zone fraction (default: %(default)s)')
    st.add_argument('--zones', type=_fractions, default=list(DEFAULT_ZONES),
                    metavar='F[,F...]',
                    help='zone fractions, comma-separated (default: '
                         + ','.join(f'{z:g}' for z in DEFAULT_ZONES) + ')')
    st.add_argument('--behaviours', type=_behaviour_list, default=list(DEFAULT_BEHAVIOURS),
                    metavar='B[,B...]',
                    help='behaviours, comma-separated, of ' + ', '.join(BEHAVIOURS)
                         + ' (default: ' + ','.join(DEFAULT_BEHAVIOURS) + ')')
    st.add_argument('--out', type=Path, default=Path('out/study'), metavar='DIR',
                    help='where to write the results and the report (default: %(default)s)')
    st.add_argument('--jobs', '-j', type=_positive_int, default=os.cpu_count() or 1,
                    help='local worker processes (default: the number of cores, '
                         '%(default)s; not used with a Dask cluster)')
    st.add_argument('--scheduler', metavar='ADDRESS',
                    help='run on the Dask cluster of this scheduler: tcp://HOST:8786, or a '
                         'scheduler file; "local" for the local pool (default: $'
                         + SCHEDULER_ENV + ' if set, else the local pool); needs Dask, the '
                         'extra "cluster": pip install consensus_agent[cluster]')
    st.add_argument('--batch', type=_positive_int, metavar='N',
                    help='runs per engine task, stepped together where they can be '
                         '(default: 1, up to 32 for long studies)')
    st.add_argument('--seed', type=_non_negative_int, default=0,
                    help='seed of the first arena; arena k has seed SEED+k (default: '
                         '%(default)s)')
    st.add_argument('--steps', type=_positive_int,
                    help="steps of a run at most (default: the arenas' step_max, 2500)")
    _add_arena_options(st)
    st.add_argument('--set', action='append', type=sweep_type(parse_set),
                    metavar='FIELD=V[,V...]',
                    help='sweep a scenario field over values (repeatable; every combination '
                         'runs), e.g. consensus.b1=5,10,20; values in the units of the '
                         'scenario files, checked against the schema')
    st.add_argument('--robots', type=sweep_type(parse_robots), metavar='N[,N...]',
                    help='large arenas of N robots each, as "generate --robots N" writes '
                         "them, instead of the paper's arena of six (several: a sweep)")
    st.add_argument('--retry-failures', action='store_true',
                    help='run again the runs of DIR that gave no result')
    st.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    st.add_argument('--quiet', '-q', action='store_true',
                    help='no line per finished run (a terminal still shows the status line)')


def safe_line() -> str:
    """Return the line that names the options ``--safe`` sets, as scenario fields."""
    from consensus_sim.contacts_study import SAFE_SET
    return '--safe: ' + ', '.join(SAFE_SET)


def cmd_run(args) -> int:
    """Run one scenario."""
    from consensus_sim.report import outcome_lines, write_summary_json, write_trajectory_csv

    scenario = load_scenario(args.scenario)
    if args.safe:
        from consensus_sim.contacts import SAFE_OPTIONS
        from consensus_sim.sweep import scenario_with
        scenario = scenario_with(args.scenario, SAFE_OPTIONS)
    if args.contacts is not None:
        scenario = replace(scenario, arena=replace(scenario.arena, contacts=args.contacts))
    print(describe(scenario), file=sys.stderr)
    if args.safe:
        print(safe_line(), file=sys.stderr)
    started = time.perf_counter()
    if args.bag is not None or args.live:
        result = _run_observed(scenario, args)
        if result is None:
            return EXIT_BAD_INPUT
    else:
        try:
            result = simulate_auto(scenario, args.behaviour, seed=args.seed, steps=args.steps,
                                   early_stop=not args.full, lasers=not args.no_lasers,
                                   path=args.path)
        except ValueError as exc:
            if args.path != 'vectorised':
                raise
            print(f'consensus-batch run: --path vectorised: {exc}', file=sys.stderr)
            return EXIT_BAD_INPUT
    elapsed = time.perf_counter() - started
    print(outcome_lines(result))
    path = result.extra.get('path', 'agents')
    print(f'  ({result.steps} steps simulated in {elapsed:.2f} s, {path} path)', file=sys.stderr)
    if args.out is not None:
        from consensus_sim.figures import write_run_figures
        out = args.out
        written = write_run_figures(result, out)
        written['trajectory'] = write_trajectory_csv(result, out / 'trajectory.csv')
        written['summary'] = write_summary_json(result, out / 'summary.json')
        for path in written.values():
            print(f'  wrote {path}')
    return 0


def _run_observed(scenario, args):
    """Run with a bag and/or the live view (consensus_sim.bag); None on bad input."""
    from consensus_agent.bagfile import MissingExtra
    from consensus_sim.bag import BagRecorder, simulate_observed

    observers, view = [], None
    try:
        if args.bag is not None:
            observers.append(BagRecorder(args.bag, lasers=not args.no_lasers))
        if args.live:
            from consensus_sim.live import LivePacer, LiveView
            view = LiveView(scenario, host=args.live_host, port=args.live_port)
            print(f'live view on {view.url}{view.exposure_note()}: connect Foxglove or '
                  'Lichtblick (see docs/recording.md)', file=sys.stderr, flush=True)
            observers.append(LivePacer(view, args.real_time_factor, args.live_wait,
                                       args.live_linger,
                                       log=lambda text: print(text, file=sys.stderr,
                                                              flush=True)))
    except (MissingExtra, FileExistsError, OSError, RuntimeError) as err:
        print(f'consensus-batch: {err}', file=sys.stderr)
        return None
    try:
        result = simulate_observed(scenario, args.behaviour, seed=args.seed, steps=args.steps,
                                   early_stop=not args.full, lasers=not args.no_lasers,
                                   observers=observers)
    finally:
        for observer in observers:
            if hasattr(observer, 'close'):
                observer.close()
        if view is not None:
            view.close()
    if args.bag is not None:
        print(f'  wrote bag {args.bag}')
    return result


def cmd_analyse(args) -> int:
    """Analyse a bag."""
    from consensus_agent.bagfile import MissingExtra
    from consensus_sim.analyse import analyse, BagError
    from consensus_sim.report import outcome_lines, write_summary_json, write_trajectory_csv

    try:
        result = analyse(args.bag, args.scenario, args.pose_source)
    except (BagError, MissingExtra) as err:
        print(f'consensus-batch: {err}', file=sys.stderr)
        return EXIT_BAD_INPUT
    info = result.extra['analysis']
    print(outcome_lines(result))
    print(f'  ({result.steps} steps of {result.scenario.step_s:g} s from {args.bag}; poses: '
          f'{info["pose_source"]}; contacts: {info["contacts"]})')
    if args.out is not None:
        from consensus_sim.figures import write_run_figures
        out = args.out
        written = write_run_figures(result, out)
        written['trajectory'] = write_trajectory_csv(result, out / 'trajectory.csv')
        written['summary'] = write_summary_json(result, out / 'summary.json')
        for path in written.values():
            print(f'  wrote {path}')
    return 0


def cmd_reproduce(args) -> int:
    """Run Table 1."""
    from consensus_sim import table1

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    from consensus_sim.contacts import SAFE_OPTIONS
    if args.safe:
        print(safe_line(), file=sys.stderr)
    rows = table1.run_table(None if args.no_figures else out, jobs=args.jobs,
                            steps=args.steps, progress=table1.stderr_progress,
                            sets=SAFE_OPTIONS if args.safe else ())
    text = table1.markdown(rows)
    (out / 'table1.md').write_text('# Table 1, reproduced\n\n' + text)
    table1.write_csv(rows, out / 'table1.csv')
    from consensus_sim.figures import plot_table_times
    plot_table_times(rows, out / 'table1.png')
    print(text)
    print(f'wrote {out / "table1.md"}, {out / "table1.csv"} and {out / "table1.png"}'
          + ('' if args.no_figures else f', and the figures of every cell in {out}'))
    print(f'({len(rows)} runs in {time.perf_counter() - started:.1f} s on {args.jobs} '
          f'process{"es" if args.jobs > 1 else ""})', file=sys.stderr)
    return 0


def cmd_list(args) -> int:
    """List the shipped scenarios."""
    for name in list_scenarios():
        print(name)
    return 0


def cmd_validate(args) -> int:
    """Validate scenario files."""
    for name in args.files:
        scenario = load_scenario(name)
        print(f'{name}: ok - {describe(scenario)}')
    return 0


def cmd_generate(args) -> int:
    """Write random arenas."""
    from consensus_sim.generator import generate, GeneratorError, GeneratorOptions
    from consensus_sim.generator import write_scenario

    options = GeneratorOptions(obstacles=args.obstacles, adjacency=args.adjacency,
                               step_max=args.steps)
    try:
        for seed in range(args.seed, args.seed + args.count):
            if args.robots is not None:
                from consensus_sim.large import large_scenario_dict
                name = 'large_%d_s%d_z%04d' % (args.robots, seed, round(args.zones * 1e4))
                data = large_scenario_dict(args.robots, seed, zone_fraction=args.zones,
                                           obstacles=args.obstacles, step_max=args.steps,
                                           name=name)
            else:
                data = generate(seed, args.zones, options)
            print(write_scenario(data, args.out / f'{data["name"]}.yaml'))
    except (GeneratorError, ValueError) as err:
        print(f'consensus-batch: {err}', file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def cmd_study(args) -> int:
    """Run a Monte Carlo study."""
    from consensus_sim.engines import EngineError, make_engine, scheduler_from
    from consensus_sim.generator import GeneratorError, GeneratorOptions
    from consensus_sim.progress import ProgressDisplay
    from consensus_sim import study
    from consensus_sim.sweep import SweepError, variants

    options = GeneratorOptions(obstacles=args.obstacles, adjacency=args.adjacency)
    display = ProgressDisplay(sys.stderr)
    try:
        combos = variants(args.set or (), args.robots)
        engine = make_engine(scheduler_from(args.scheduler), args.jobs)
    except (SweepError, EngineError) as err:
        print(f'consensus-batch: {err}', file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        with engine:
            rows, facts = study.run_study(
                args.out, runs=args.runs, zones=args.zones, behaviours=args.behaviours,
                seed=args.seed, jobs=args.jobs, steps=args.steps, options=options,
                progress=None if args.quiet else display.line, variants=combos,
                engine=engine, batch=args.batch, display=display,
                retry_failures=args.retry_failures)
    except (GeneratorError, study.StudyError) as err:
        print(f'consensus-batch: {err}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except EngineError as err:
        print(f'consensus-batch: {err}', file=sys.stderr)
        return 1
    written = study.write_report(args.out, rows, facts,
                                 study.settings_dict(options, args.steps, combos),
                                 args.seed, figures=not args.no_figures)
    print((args.out / 'report.md').read_text())
    print('wrote ' + ', '.join(str(p) for p in written.values()))
    print(f'({facts["ran"]} runs in {facts["wall_s"]:.1f} s on {facts["engine"]}; '
          f'{facts["failed"]} gave no result; {facts["skipped"]} already done)',
          file=sys.stderr)
    return 0


COMMANDS = {'run': cmd_run, 'reproduce': cmd_reproduce, 'list': cmd_list,
            'validate': cmd_validate, 'generate': cmd_generate, 'study': cmd_study,
            'analyse': cmd_analyse}


def main(argv: Optional[List[str]] = None) -> int:
    """Run ``consensus-batch``; return the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ScenarioError as err:
        print(f'consensus-batch: invalid scenario: {err}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print('consensus-batch: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
