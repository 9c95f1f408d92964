"""Tests of the run and Table 1 figures (headless, no ROS)."""

import math
import os
from pathlib import Path
import subprocess
import sys

from consensus_agent.scenario import Arena
from consensus_agent.scenario import ConsensusParams
from consensus_agent.scenario import MotionLimits
from consensus_agent.scenario import Robot
from consensus_agent.scenario import Scenario
from consensus_agent.scenario import Units
from consensus_sim import figures
from consensus_sim.recording import Outcome
from consensus_sim.recording import RunResult
from matplotlib.colors import to_rgb
import matplotlib.image as mpimg
import numpy as np
import pytest

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
REPO = Path(__file__).resolve().parents[1]
STEPS = 300
MODE_NAMES = ('WAIT', 'CONSENSUS', 'BACKTRACK', 'HALT')


def _box(x0, x1, y0, y1):
    return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))


def _scenario(n=3):
    starts = [(40.0, 40.0), (360.0, 60.0), (200.0, 260.0)][:n]
    return Scenario(
        name='synthetic',
        source='test',
        units=Units(length='px', metres_per_unit=0.001, step_s=0.2),
        arena=Arena(width=400.0, height=300.0, x_min=10.0, x_max=390.0,
                    y_min=12.0, y_max=288.0),
        robots=tuple(Robot(id=i + 1, x=x, y=y, heading=0.0)
                     for i, (x, y) in enumerate(starts)),
        robot_radius=5.0,
        adjacency=tuple(tuple(int(i != j) for j in range(n)) for i in range(n)),
        link_delay_s=tuple(tuple(0.0 for _ in range(n)) for _ in range(n)),
        zones=(_box(60.0, 130.0, 150.0, 220.0),),
        obstacles=(_box(250.0, 280.0, 180.0, 210.0),),
        motion=MotionLimits(v_max=10.0, v_min=-10.0, accel=2.5, decel=12.5,
                            omega_max=1.0),
        consensus=ConsensusParams(ccr=20.0, step_min=10, step_max=STEPS, b1=5, b2=10,
                                  phi_b=math.radians(45.0)),
    )


def _result(reached=True, false_consensus=False, n=3):
    scenario = _scenario(n)
    starts = np.array([(r.x, r.y) for r in scenario.robots])
    goal = starts.mean(axis=0)
    frac = np.clip(np.arange(STEPS + 1) / (0.8 * STEPS), 0.0, 1.0)
    xy = starts[None] + frac[:, None, None] * (goal - starts)[None]
    states = np.zeros((STEPS + 1, n, 5))
    states[:, :, 0:2] = xy
    heading = np.arctan2(goal[1] - starts[:, 1], goal[0] - starts[:, 0])
    states[:, :, 2] = heading[None]
    states[:, :, 3] = np.where(frac < 1.0, 1.0, 0.0)[:, None]
    modes = np.ones((STEPS + 1, n), dtype=int)
    modes[:10] = 0
    modes[100:120, 0] = 2           # robot 1 backs up once
    heard = np.full((STEPS + 1, n), n - 1)
    heard[:10] = 0
    heard[95:125, 0] = 0
    if false_consensus:
        heard[200:, 1] = 0
    outcome = Outcome(
        reached=reached,
        step=240 if reached else None,
        time_s=48.0 if reached else None,
        steps_run=STEPS,
        backtracks=[1] + [0] * (n - 1),
        path_length=[float(np.hypot(*(goal - s))) for s in starts],
        disconnected_s=[0.0] * n,
        false_consensus=false_consensus,
        false_consensus_agents=[2] if false_consensus else [],
        collisions=1,
        collisions_per_agent=[1] + [0] * (n - 1),
        consensus_point=(float(goal[0]), float(goal[1])),
    )
    return RunResult(scenario=scenario, behaviour='backtracking', seed=3,
                     t=np.arange(STEPS + 1) * 0.2, states=states, modes=modes,
                     mode_names=MODE_NAMES, heard=heard, outcome=outcome,
                     extra={'collision_points': [(150.0, 100.0)]})


def _table_rows():
    paper = {'backtracking': {('A', 0.03): 187.6, ('A', 0.05): 248.4,
                              ('B', 0.03): 96.6, ('B', 0.05): 98.2,
                              ('C', 0.03): 60.4, ('C', 0.05): 73.2},
             'history': {('A', 0.03): 133.0, ('A', 0.05): 133.0,
                         ('B', 0.03): 68.4, ('B', 0.05): 68.4,
                         ('C', 0.03): 41.8, ('C', 0.05): 41.8}}
    rows = []
    for case in 'ABC':
        for zones in (0.03, 0.05):
            for behaviour in ('memoryless', 'peer', 'backtracking', 'history'):
                ref = paper.get(behaviour, {}).get((case, zones))
                reached = ref is not None and not (case == 'C' and zones == 0.05
                                                   and behaviour == 'history')
                rows.append({'case': case, 'zones': zones, 'behaviour': behaviour,
                             'reached': reached,
                             'time_s': ref * 1.05 if reached else None,
                             'paper_time_s': ref})
    return rows


def _read_png(path, size):
    path = Path(path)
    assert path.is_file()
    with open(path, 'rb') as stream:
        assert stream.read(8) == PNG_MAGIC
    assert path.stat().st_size < 500 * 1024
    image = mpimg.imread(str(path))
    assert image.shape[1] == size[0]
    assert image.shape[0] == size[1]
    return image[:, :, :3]


def _distinct_colours(rgb):
    codes = np.round(rgb * 255).astype(np.int64).reshape(-1, 3)
    return len(np.unique(codes[:, 0] * 65536 + codes[:, 1] * 256 + codes[:, 2]))


def _pixels_of(rgb, colour, tol=2.5 / 255):
    target = np.array(to_rgb(colour))
    return int(np.all(np.abs(rgb - target) <= tol, axis=-1).sum())


def _figure_texts(fig):
    texts = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        texts.extend(t.get_text() for t in ax.texts)
        texts.append(ax.get_title())
    return '\n'.join(texts)


def test_plot_trajectories_png(tmp_path):
    """Write the trajectory PNG and check its size and content."""
    out = figures.plot_trajectories(_result(), tmp_path / 'traj.png')
    assert out == tmp_path / 'traj.png'
    rgb = _read_png(out, figures.TRAJECTORY_PX)
    assert _distinct_colours(rgb) > 50
    assert _pixels_of(rgb, figures.ZONE_COLOUR) > 2000
    assert _pixels_of(rgb, figures.OBSTACLE_COLOUR) > 500
    for i in range(3):
        assert _pixels_of(rgb, figures.robot_colour(i)) > 30


def test_plot_trajectories_accepts_str_path_and_creates_dirs(tmp_path):
    """Accept a str path and create missing parent folders."""
    target = tmp_path / 'a' / 'b' / 'traj.png'
    out = figures.plot_trajectories(_result(n=2), str(target))
    assert out == target and target.is_file()


def test_plot_distance_png(tmp_path):
    """Write the distance PNG and check its size and content."""
    out = figures.plot_distance_from_origin(_result(), tmp_path / 'dist.png')
    rgb = _read_png(out, figures.DISTANCE_PX)
    assert _distinct_colours(rgb) > 50
    for i in range(3):
        assert _pixels_of(rgb, figures.robot_colour(i)) > 100


def test_write_run_figures(tmp_path):
    """Write both run figures with and without a stem."""
    paths = figures.write_run_figures(_result(), tmp_path / 'run', stem='bt_')
    assert set(paths) == {'trajectories', 'distance'}
    assert paths['trajectories'].name == 'bt_trajectories.png'
    assert paths['distance'].name == 'bt_distance.png'
    _read_png(paths['trajectories'], figures.TRAJECTORY_PX)
    _read_png(paths['distance'], figures.DISTANCE_PX)
    plain = figures.write_run_figures(_result(), tmp_path)
    assert plain['trajectories'].name == 'trajectories.png'


def test_outcome_text_reached():
    """Describe a reached consensus with time, steps and back-tracks."""
    text = figures.outcome_text(_result())
    assert text.startswith('consensus at 48.0 s (240 steps)')
    assert 'back-tracks R1:1 R2:0 R3:0' in text
    assert 'FALSE CONSENSUS' not in text


def test_false_consensus_title(tmp_path):
    """Show a failed run with a false consensus in the title."""
    result = _result(reached=False, false_consensus=True)
    text = figures.outcome_text(result)
    assert text.startswith('no consensus in %d steps' % STEPS)
    assert 'FALSE CONSENSUS: R2' in text
    fig = figures.make_trajectories_figure(result)
    titles = _figure_texts(fig)
    assert 'synthetic' in titles and 'backtracking' in titles
    assert 'FALSE CONSENSUS: R2' in titles
    assert '1 px = 1 mm' in titles
    rgb = _read_png(figures.plot_trajectories(result, tmp_path / 't.png'),
                    figures.TRAJECTORY_PX)
    assert _pixels_of(rgb, figures.ZONE_COLOUR) > 2000
    _read_png(figures.plot_distance_from_origin(result, tmp_path / 'd.png'),
              figures.DISTANCE_PX)


def test_trajectory_markers():
    """Draw back-track and collision markers, legend and arrows."""
    fig = figures.make_trajectories_figure(_result())
    ax = fig.axes[0]
    markers = [line.get_marker() for line in ax.get_lines()]
    assert 'x' in markers           # back-track start of robot 1
    assert '*' in markers           # the recorded collision point
    assert ax.get_xlabel() == 'x [px]' and ax.get_ylabel() == 'y [px]'
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:3] == ['R1', 'R2', 'R3']
    arrows = [c for c in ax.collections if c.__class__.__name__ == 'Quiver']
    assert len(arrows) == 3
    assert all(8 <= len(q.U) <= 12 for q in arrows)


def test_distance_figure_axes():
    """Label the axes, mark the consensus time and the cut-off rug."""
    fig = figures.make_distance_figure(_result())
    main, rug = fig.axes[:2]
    assert main.get_ylabel() == 'distance from origin [px]'
    assert rug.get_xlabel() == 'time [s]'
    dashed = [line for line in main.get_lines() if line.get_linestyle() == '--']
    assert dashed and dashed[0].get_xdata()[0] == pytest.approx(48.0)
    assert len(rug.collections) == 3    # every robot was cut off at some time


def test_plot_table_times(tmp_path):
    """Draw the Table 1 chart of 24 rows with dashes for no consensus."""
    rows = _table_rows()
    assert len(rows) == 24
    out = figures.plot_table_times(rows, tmp_path / 'table.png')
    rgb = _read_png(out, figures.TABLE_PX)
    assert _distinct_colours(rgb) > 20
    fig = figures.make_table_figure(rows)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()][0].startswith('A-1')
    dashes = [t for t in ax.texts if t.get_text() == '\u2013']
    assert len(dashes) == 13        # 12 memoryless/peer cells and C-2 history


def test_scale_note_and_colours():
    """Format the metric scale and share the robot colours."""
    assert figures.scale_note(_scenario()) == '1 px = 1 mm'
    assert figures.robot_colours(3) == [figures.robot_colour(i) for i in range(3)]
    assert len(set(figures.robot_colours(9))) == 9


def test_no_pyplot_import():
    """Import the module without pulling in pyplot."""
    code = ('import sys\n'
            'import consensus_sim.figures\n'
            'assert "matplotlib.pyplot" not in sys.modules\n')
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO), env.get('PYTHONPATH', '')])
    subprocess.run([sys.executable, '-c', code], check=True, cwd=str(REPO), env=env,
                   timeout=60)


@pytest.fixture(scope='module')
def crowd_result():
    from consensus_sim.batch import simulate
    from consensus_sim.large import large_scenario
    result = simulate(large_scenario(20, 1, zone_fraction=0.05), steps=150)
    assert sum(result.outcome.backtracks) > 0       # something to summarise
    return result


def test_a_crowd_is_drawn_without_a_name_per_robot(crowd_result):
    fig = figures.make_trajectories_figure(crowd_result)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[0] == 'path (20 robots)' and 'R1' not in labels
    assert not ax.texts                              # no start annotations
    arrows = [c for c in ax.collections if c.__class__.__name__ == 'Quiver']
    assert all(len(q.U) <= 3 for q in arrows)
    text = figures.outcome_text(crowd_result)
    backtracks = crowd_result.outcome.backtracks
    assert 'back-tracks %d by %d of 20 robots' % (
        sum(backtracks), sum(1 for b in backtracks if b)) in text
    assert 'R1:' not in text
    rug = figures.make_distance_figure(crowd_result).axes[1]
    assert len(rug.images) == 1 and not rug.collections   # one image, not 20 bars


def test_outcome_lines_summarise_a_crowd(crowd_result):
    from consensus_sim.report import outcome_lines
    lines = outcome_lines(crowd_result).splitlines()
    backtracks = crowd_result.outcome.backtracks
    assert lines[1].split(':', 1)[1].strip().startswith('total %d, median' % sum(backtracks))
    assert all(len(line) < 160 for line in lines)
