# yaml-language-server: $schema=../../schema/sweep.schema.json
# The dynamic-scenario sweep (docs/replanning.md): 50 seeded scenarios of random walkers, 20 on each
# paper world and 10 on MovingAI's arena (5 of the committed arena-50 problems, 2 walker seeds
# each); CQL and IQL (3 seeds) and the exact references plan on the static map, and every plan is
# driven by a TurtleBot3 Burger that senses with its LDS-01 and replans on its belief alone
# (predict_s 0: the walkers held where they were seen, not tracked). Made with
#   iqlsim sweep docs/results/dynamic/sweep.yaml --out docs/results/dynamic
# and its contrasts: the same scenarios driven blind (docs/results/dynamic_blind/sweep.yaml), and
# with the walkers' sweeps predicted (docs/results/dynamic_predict/sweep.yaml).
name: dynamic-50
description: "50 seeded walker scenarios on the paper worlds and MovingAI's arena, the Burger replanning with its LiDAR on its belief alone (no prediction, predict_s 0)"
maps:
  - world: two_walls
    walkers: {count: 3, speed: 0.5, seeds: 20}
  - world: mixed_obstacles
    walkers: {count: 3, speed: 0.5, seeds: 20}
  - movingai: ../../../tests/fixtures/maps/movingai/arena.map
    scen: ../arena/arena-50.scen
    problems: 0-4
    walkers: {count: 6, speed: 0.5, seeds: 2}
planners: [cql, iql]
states: [cell]
protocols: [anneal]
seeds: 3
simulate: true
robots: [burger]
replan: {replan: replan, predict_s: 0.0}
