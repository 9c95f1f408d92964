# Start set II with no-comm zones on 5% of the interior (reference layout).
# Units as in paper_defaults.yaml: px (1 px = 1 mm), 1 step = T = 0.2 s,
# A[i][j] = 1 means agent i receives agent j's broadcast.
#
# Reference layout of the design notes (the paper's figures are lost): the
# three zones of the 3% layout grown to 110 x 110 px about the same centres,
# plus a fourth: 4 * 12100 / 966896 = 5.01%.
name: paper_set2_5pct
description: Start set II, four no-comm zones (5.01% of the interior), two obstacles.
extends: paper_set2_3pct.yaml
communication:
  zones:
    - box: [335, 445, 339.5, 449.5]
    - box: [980, 1090, 185.5, 295.5]
    - box: [557, 667, 428.5, 538.5]
    - box: [405, 515, 155, 265]
