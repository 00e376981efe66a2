name: default
description: >
  The study's six variants as they are, and every 7-DoF scenario (iiwa-reach,
  panda-shelf, panda-table) with its obstacles and goal moved by seeded offsets
  (uniform in [-s, s] per axis, as the gymnasium env's obstacle_spread/goal_spread) in
  three difficulty levels, six instances each: 6 + 3 x 3 x 6 = 60 instances. An
  instance is reproducible from (family, seed).
families:
  - {name: study, scenarios: [paper-two-link, paper-elbow], variants: [test1, test2, test3]}
  - {name: iiwa-easy, scenarios: [iiwa-reach], variants: [balanced], obstacle_spread: 0.02, goal_spread: 0.02, seeds: 6}
  - {name: iiwa-medium, scenarios: [iiwa-reach], variants: [balanced], obstacle_spread: 0.05, goal_spread: 0.05, seeds: 6}
  - {name: iiwa-hard, scenarios: [iiwa-reach], variants: [balanced], obstacle_spread: 0.1, goal_spread: 0.1, seeds: 6}
  - {name: panda-shelf-easy, scenarios: [panda-shelf], variants: [balanced], obstacle_spread: 0.02, goal_spread: 0.02, seeds: 6}
  - {name: panda-shelf-medium, scenarios: [panda-shelf], variants: [balanced], obstacle_spread: 0.05, goal_spread: 0.05, seeds: 6}
  - {name: panda-shelf-hard, scenarios: [panda-shelf], variants: [balanced], obstacle_spread: 0.1, goal_spread: 0.1, seeds: 6}
  - {name: panda-table-easy, scenarios: [panda-table], variants: [balanced], obstacle_spread: 0.02, goal_spread: 0.02, seeds: 6}
  - {name: panda-table-medium, scenarios: [panda-table], variants: [balanced], obstacle_spread: 0.05, goal_spread: 0.05, seeds: 6}
  - {name: panda-table-hard, scenarios: [panda-table], variants: [balanced], obstacle_spread: 0.1, goal_spread: 0.1, seeds: 6}
quick: [study/paper-two-link/test2/0, iiwa-easy/iiwa-reach/balanced/0, panda-table-medium/panda-table/balanced/1]
