# Table 1 of the paper, case C-2: start set I, no-comm zones on 5% of the interior.
# Units as in paper_defaults.yaml: px (1 px = 1 mm), kinematics per step,
# 1 step = T = 0.2 s; A[i][j] = 1 means agent i receives agent j's broadcast.
# Zones and obstacles: the reference layout of paper_set1_5pct.yaml.
name: case_c_5pct
description: >-
  Table 1 case C-2: a = 0.3, d = 1.0, v_max = 3.0 px/step, ccr = 40 px,
  step_min = 5, b1 = 5, b2 = 15, start set I, zones on 5% of the interior.
extends: paper_set1_5pct.yaml
motion:
  v_max: 3.0                        # px/step
  v_min: -3.0                       # px/step (v_min = -v_max)
  accel: 0.3                        # a, px/step^2
  decel: 1.0                        # d, px/step^2
consensus:
  ccr: 40                           # px
  step_min: 5                       # steps
  step_max: 2500                    # steps; the paper says 800, shorter than its own A-2 time
  b1: 5                             # steps
  b2: 15                            # steps
paper:                              # what Table 1 reports for this case
  case: C
  zones: 0.05
  time_s:                           # consensus time, s; null: the paper reports none ("-")
    backtracking: 73.2
    history: 41.8
    memoryless: null
    peer: null
  backtracks_last: 7                # back-tracks of the last robot to arrive
