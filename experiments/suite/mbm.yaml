name: mbm
description: >
  MotionBenchMaker's four Panda families (Chamzas et al., RA-L 2022; the problem files
  vendored under mbm/ with their BSD licence): bookshelf_small, box, cage and table_pick,
  25 problems each, drawn as MBM's C++ draws them (base offset, the World variation,
  each object's own, a goal query grounded by collision-free IK within MBM's 0.05) and
  kept in mbm/drawn/ so that they are drawn once. The start is the robot file's; the
  goal the grounded tool pose with the query's tolerances; the fingers are held open.
  Costed as viapoint's balanced variant (obstacle, time, power, position).
families:
  - {name: mbm-bookshelf, mbm: mbm/configs/problems/bookshelf_small_panda.yaml, variants: [balanced], seeds: 25}
  - {name: mbm-box, mbm: mbm/configs/problems/box_panda.yaml, variants: [balanced], seeds: 25}
  - {name: mbm-cage, mbm: mbm/configs/problems/cage_panda.yaml, variants: [balanced], seeds: 25}
  - {name: mbm-table-pick, mbm: mbm/configs/problems/table_pick_panda.yaml, variants: [balanced], seeds: 25}
quick: [mbm-bookshelf/bookshelf_small_panda/balanced/0, mbm-box/box_panda/balanced/0,
        mbm-cage/cage_panda/balanced/0, mbm-table-pick/table_pick_panda/balanced/0]
