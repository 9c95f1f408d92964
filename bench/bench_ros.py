"""
Benchmark the ROS nodes in lock-step (a benchmark, not a test).

A six-agent lock-step run (the simulator node plus the agents over Fast DDS)
in four configurations, measured side by side in one run and repeated
round-robin so that a busy moment of the machine hits all of them alike:

* one process per agent, EventsExecutor;
* one process per agent, SingleThreadedExecutor;
* every agent in one ``fleet`` process, EventsExecutor;
* every agent in one ``fleet`` process, SingleThreadedExecutor;
* every agent as an object of one ``swarm`` node (the simulator in
  ``aggregate`` mode: one table of samples and one of commands per step),
  EventsExecutor, then SingleThreadedExecutor.

The simulator uses the same executor as the agents.  Reported per
configuration, medians over the repeats: the real-time factor (simulated
seconds per wall second at the scenario's T, 0.2 s), the per-step latency
from the start of the simulator's publication of a sample to the last
robot's cmd_vel (median and 99th percentile of the steps of a run), the
wall time of the stepping and the CPU time of all processes per simulated
second.  Usage::

    .venv/bin/python bench/bench_ros.py [--scenario case_c_5pct] [--repeats 3]
        [--behaviour backtracking] [--steps N] [--layouts processes,fleet,swarm]

Run from a checkout after scripts/bootstrap.sh (AMENT_PREFIX_PATH is set to
the venv when unset).  Every run uses a random ROS_DOMAIN_ID of its own.
"""

import argparse
import json
import os
from pathlib import Path
import random
import resource
import statistics
import subprocess
import sys
import tempfile

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / 'test'))

from consensus_agent.scenario_loader import load_scenario  # noqa: E402, I100
from harness import stop_processes  # noqa: E402
CONFIGS = (('processes', 'events'), ('processes', 'single'),
           ('fleet', 'events'), ('fleet', 'single'),
           ('swarm', 'events'), ('swarm', 'single'))
LAYOUT_NAMES = {'processes': 'one process each', 'fleet': 'one fleet process',
                'swarm': 'one swarm process'}


def executable(name):
    """Return the path ``ros2 run consensus_agent <name>`` would run."""
    os.environ.setdefault('AMENT_PREFIX_PATH', str(Path(sys.executable).parent.parent))
    try:
        from ament_index_python.packages import get_package_prefix
        path = Path(get_package_prefix('consensus_agent')) / 'lib' / 'consensus_agent' / name
        if path.is_file():
            return str(path)
    except (ImportError, LookupError, ValueError, OSError):
        pass
    return str(Path(sys.executable).with_name(name))


def children_cpu():
    """Return the CPU time (user + system, s) of the waited-for children so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_once(out, scenario, behaviour, layout, executor, steps=None, timeout=600.0):
    """Run the simulator and the agents once; return the simulator's timing."""
    n = load_scenario(scenario).n
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 99)), PYTHONUNBUFFERED='1')
    env.setdefault('AMENT_PREFIX_PATH', str(Path(sys.executable).parent.parent))
    if not env.get('ROS_LOCALHOST_ONLY'):
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    shared = ['-p', 'scenario:=' + scenario, '-p', 'behaviour:=' + behaviour,
              '-p', 'lockstep:=true', '-p', 'executor:=' + executor]
    if layout == 'swarm':
        agents = [[executable('swarm'), '--ros-args', *shared, '-p', 'use_sim_time:=true']]
        shared = shared + ['-p', 'aggregate:=true']
    elif layout == 'fleet':
        agents = [[executable('fleet'), '--ids', ','.join(str(i) for i in range(1, n + 1)),
                   '--ros-args', *shared, '-p', 'use_sim_time:=true']]
    else:
        agents = [[executable('agent'), '--ros-args', '-p', 'id:=%d' % i, *shared,
                   '-p', 'use_sim_time:=true'] for i in range(1, n + 1)]
    sim = [executable('sim'), '--ros-args', *shared, '-p', 'out_dir:=' + str(out),
           '-p', 'write_figures:=false', '-p', 'markers_period:=0.0']
    if steps:
        sim += ['-p', 'steps:=%d' % steps]
    out.mkdir(parents=True, exist_ok=True)
    procs = []
    cpu_before = children_cpu()
    try:
        with (out / 'processes.log').open('w') as log:
            for cmd in agents:
                procs.append(subprocess.Popen(cmd, env=env, stdout=log,
                                              stderr=subprocess.STDOUT))
            procs.append(subprocess.Popen(sim, env=env, stdout=log, stderr=subprocess.STDOUT))
            rc = procs[-1].wait(timeout=timeout)
    finally:
        stop_processes(procs, grace=5.0)
    if rc != 0:
        raise RuntimeError('sim exited with %s; see %s' % (rc, out / 'processes.log'))
    timing = json.loads((out / 'timing.json').read_text())
    sim_seconds = timing['steps'] * load_scenario(scenario).step_s
    timing['cpu_per_sim_s'] = (children_cpu() - cpu_before) / sim_seconds
    return timing


def main(argv=None):
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scenario', default='case_c_5pct')
    parser.add_argument('--behaviour', default='backtracking')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--steps', type=int, default=None,
                        help='steps per run (default: until settled, as the batch tool)')
    parser.add_argument('--layouts', default=','.join(LAYOUT_NAMES),
                        help='layouts to run, comma-separated (default: all)')
    args = parser.parse_args(argv)
    layouts = args.layouts.split(',')
    unknown = sorted(set(layouts) - set(LAYOUT_NAMES))
    if unknown:
        parser.error('unknown layouts %s; expected some of %s' % (unknown, ','.join(LAYOUT_NAMES)))
    configs = [c for c in CONFIGS if c[0] in layouts]
    results = {config: [] for config in configs}
    with tempfile.TemporaryDirectory(prefix='bench_ros_') as tmp:
        for repeat in range(args.repeats):
            for layout, executor in configs:
                out = Path(tmp) / ('%s_%s_%d' % (layout, executor, repeat))
                timing = run_once(out, args.scenario, args.behaviour, layout, executor,
                                  args.steps)
                results[(layout, executor)].append(timing)
                print('  repeat %d %-9s %-6s RTF %5.1f  cmd latency median %5.2f ms '
                      'p99 %6.2f ms' % (repeat + 1, layout, executor,
                                        timing['real_time_factor'],
                                        timing['cmd_latency_median_ms'],
                                        timing['cmd_latency_p99_ms']), flush=True)
    steps = results[configs[0]][0]['steps']
    print('\n%s / %s, %d steps, T = %g s, medians of %d repeats (%d cores)' % (
        args.scenario, args.behaviour, steps, load_scenario(args.scenario).step_s,
        args.repeats, os.cpu_count() or 0))
    header = ('agents', 'executor', 'RTF', 'latency med ms', 'latency p99 ms', 'wall s',
              'CPU s/sim s')
    print('| ' + ' | '.join(header) + ' |')
    print('|' + '|'.join('---' for _ in header) + '|')
    for (layout, executor), runs in results.items():
        def med(key):
            return statistics.median(run[key] for run in runs)
        print('| %s | %s | %.1f | %.2f | %.2f | %.2f | %.3f |' % (
            LAYOUT_NAMES[layout], executor,
            med('real_time_factor'), med('cmd_latency_median_ms'),
            med('cmd_latency_p99_ms'), med('wall_s'), med('cpu_per_sim_s')))


if __name__ == '__main__':
    main()
