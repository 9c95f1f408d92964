# Table 1 of the paper, case A-2: start set I, no-comm zones on 5% of the interior.
# Units as in paper_defaults.yaml: px (1 px = 1 mm), kinematics per step,
# 1 step = T = 0.2 s; A[i][j] = 1 means agent i receives agent j's broadcast.
# Zones and obstacles: the reference layout of paper_set1_5pct.yaml.
name: case_a_5pct
description: >-
  Table 1 case A-2: a = 0.05, d = 0.25, v_max = 1.0 px/step, ccr = 30 px,
  step_min = 20, b1 = 20, b2 = 20, start set I, zones on 5% of the interior.
extends: paper_set1_5pct.yaml
motion:
  v_max: 1.0                        # px/step
  v_min: -1.0                       # px/step (v_min = -v_max)
  accel: 0.05                       # a, px/step^2
  decel: 0.25                       # d, px/step^2
consensus:
  ccr: 30                           # px
  step_min: 20                      # steps
  step_max: 2500                    # steps; the paper says 800, shorter than its own A-2 time
  b1: 20                            # steps
  b2: 20                            # steps
paper:                              # what Table 1 reports for this case
  case: A
  zones: 0.05
  time_s:                           # consensus time, s; null: the paper reports none ("-")
    backtracking: 248.4
    history: 133.0
    memoryless: null
    peer: null
  backtracks_last: 13               # back-tracks of the last robot to arrive
