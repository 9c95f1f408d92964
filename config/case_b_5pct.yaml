# Table 1 of the paper, case B-2: start set II, no-comm zones on 5% of the interior.
# Units as in paper_defaults.yaml: px (1 px = 1 mm), kinematics per step,
# 1 step = T = 0.2 s; A[i][j] = 1 means agent i receives agent j's broadcast.
# Zones and obstacles: the reference layout of paper_set2_5pct.yaml.
name: case_b_5pct
description: >-
  Table 1 case B-2: a = 0.1, d = 0.5, v_max = 2.0 px/step, ccr = 50 px,
  step_min = 10, b1 = 10, b2 = 20, start set II, zones on 5% of the interior.
extends: paper_set2_5pct.yaml
motion:
  v_max: 2.0                        # px/step
  v_min: -2.0                       # px/step (v_min = -v_max)
  accel: 0.1                        # a, px/step^2
  decel: 0.5                        # d, px/step^2
consensus:
  ccr: 50                           # px
  step_min: 10                      # steps
  step_max: 2500                    # steps; the paper says 800, shorter than its own A-2 time
  b1: 10                            # steps
  b2: 20                            # steps
paper:                              # what Table 1 reports for this case
  case: B
  zones: 0.05
  time_s:                           # consensus time, s; null: the paper reports none ("-")
    backtracking: 98.2
    history: 68.4
    memoryless: null
    peer: null
  backtracks_last: 9                # back-tracks of the last robot to arrive
