# Defaults of the paper's simulations (section 6), as a complete scenario.
#
# Units: lengths in px; 1 px = 1 mm on the real robots (metres_per_unit 0.001).
# Time: `time: step` means kinematic values are per step, and 1 step = T = 0.2 s
# (the paper's times imply it: Table 1 seconds / steps). The loader converts to
# per second: v_max 2 px/step = 10 px/s, a 0.1 px/step^2 = 2.5 px/s^2,
# turn rate 30 deg/step = 150 deg/s. Delays (*_s) are always in seconds.
# Adjacency: A[i][j] = 1 means agent i receives agent j's broadcast (row i is
# the receiver; robot ids are 1..n in the order of robots.start).
#
# Start set I, no no-comm zones, no obstacles. The other paper scenarios extend
# this file and change only what differs.
name: paper_defaults
description: >-
  Section-6 defaults of the paper: 1412 x 773 px arena, six agents from start
  set I, matrix A1, no zones, no obstacles, back-tracking.

units:
  length: px
  metres_per_unit: 0.001
  time: step
  step_s: 0.2

arena:
  size: [1412, 773]                 # px, origin at the south-west corner
  walls: {x_min: 26, x_max: 1384, y_min: 35, y_max: 747}   # free interior 1358 x 712

robots:
  radius: 5                         # px
  heading_deg: 0                    # start heading of every robot (not given by the paper)
  start:                            # set I (paper Figs. 4 and 6), robots 1..6
    - [86, 244]
    - [117, 663]
    - [1225, 639]
    - [1084, 127]
    - [616, 173]
    - [326, 80]

communication:
  # A1 of the paper: A[i][j] = 1 means robot i+1 receives robot j+1 (directed,
  # strongly connected). Inside a no-comm zone no link exists (A2 = 0).
  adjacency:
    - [0, 1, 0, 1, 0, 1]
    - [1, 0, 1, 0, 1, 0]
    - [0, 1, 0, 1, 1, 1]
    - [1, 0, 1, 0, 1, 0]
    - [0, 1, 0, 1, 0, 1]
    - [1, 1, 0, 1, 1, 0]
  processing_delay_s: 0.1           # tau_i, s
  link_delay_s: 0.6                 # tau_j of every link, s (the paper's upper bound)
  zones: []

obstacles: []

motion:                             # per step (units.time)
  v_max: 2.0                        # px/step
  v_min: -2.0                       # px/step, reverse for back-tracking
  accel: 0.1                        # a, px/step^2
  decel: 0.5                        # d, px/step^2
  turn_rate_max_deg: 30.0           # deg/step

consensus:
  ccr: 30                           # consensus circle radius, px
  step_min: 10                      # steps of broadcast only
  step_max: 800                     # steps of a run (the paper: 800 with switching)
  b1: 5                             # steps of reversing in a back-track
  b2: 10                            # steps forward after the turn
  phi_b_deg: 45                     # turn after backing up
  peer_gain: 0.02                   # 1/step (0.1 /s), peer law v = min(v_max, gain * r); ours
  # backtrack_max_steps defaults to 4 * b1

laser:                              # paper section 5
  beams: 181
  fov_deg: 180
  range_max: 300                    # px
  range_min: 0                      # px

avoidance:                          # paper section 5, in order of priority
  halt_distance: 5                  # rule 1: halt if anything is this close in +-90 deg
  front_distance: 150               # rule 2: obstacle this close within +-front_half_angle
  front_half_angle_deg: 2
  sector_deg: 4                     #   ... turn to the nearest free sector of this width
  corridor_half_width: 5            # rule 3: within corridor_half_width / sin(angle)
  corridor_angles_deg: [3, 60]
  side_distance: 8                  # rule 4: within this distance at +-61..90 deg
  side_angles_deg: [61, 90]
  min_turn_deg: 1
  max_turn_deg: 30

run:
  behaviour: backtracking           # memoryless, peer, backtracking or history
  seed: 0
