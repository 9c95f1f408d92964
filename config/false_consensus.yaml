# History following's false consensus (the situation of the paper's Fig. 7).
# Units as in paper_defaults.yaml: px (1 px = 1 mm), kinematics per step,
# 1 step = T = 0.2 s; A[i][j] = 1 means agent i receives agent j's broadcast.
#
# One no-comm zone, 198 x 109 px (2.23% of the interior), lies across robot 2's
# way to the group. Robot 2 enters it at about 14 s, still steering for the
# point it computed before the radio went. With `history` it halts within ccr
# of that point, at (819, 306), 31 px inside the zone, and hears no one again,
# while robots 1, 3, 4, 5 and 6 settle around (964, 235): no consensus, false
# consensus by robot 2. With `history_backtrack` robot 2, on reaching the point
# still cut off, reverses out of the zone the way it came, hears the group
# again and crosses the zone toward the new point: consensus at 80.2 s with
# one back-track. Back-tracking alone does not reach consensus here in 500 s
# (the group's meeting point drifts onto the zone and the robots back-track
# around it), memoryless neither (robots 1 and 2 wait in the zone).
name: false_consensus
description: >-
  Start poses of a random arena (seed 3) with one no-comm zone on robot 2's
  way: history following halts robot 2 inside the zone at its remembered point
  (false consensus, paper Fig. 7); history_backtrack reaches consensus.
extends: paper_defaults.yaml
robots:
  start:                            # [x, y, heading_deg], robots 1..6
    - [377, 328, 278]
    - [609, 417, 122]
    - [1245, 274, 198]
    - [1034, 479, 187]
    - [819, 246, 335]
    - [1288, 55, 122]
communication:
  zones:
    - box: [652, 850, 264, 373]
consensus:
  step_max: 2500                    # steps (500 s), as in Table 1
run:
  behaviour: history
