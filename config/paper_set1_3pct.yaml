# Start set I with no-comm zones on 3% of the interior (reference layout).
# Units as in paper_defaults.yaml: px (1 px = 1 mm), 1 step = T = 0.2 s,
# A[i][j] = 1 means agent i receives agent j's broadcast.
#
# The paper's zone and obstacle layouts are lost with its figures; these are
# the reference layouts of the design notes: axis-aligned boxes
# [x0, x1, y0, y1] on the agents' straight paths to the centre. Here the first
# three zones of the 5% layout, each shrunk to 100 x 97 px about the same
# centre: 3 * 9700 / 966896 = 3.01%.
name: paper_set1_3pct
description: Start set I, three no-comm zones (3.01% of the interior), two obstacles.
extends: paper_defaults.yaml
communication:
  zones:
    - box: [900, 1000, 456.5, 553.5]
    - box: [305, 405, 446.5, 543.5]
    - box: [795, 895, 176.5, 273.5]
obstacles:
  - box: [780, 830, 400, 470]
  - box: [235, 275, 530, 590]
