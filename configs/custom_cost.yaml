# A secondary cost of your own: the paper's joint-limit experiment with the cost of
# custom_cost.py, H = −½ (q₂ − 90°)², which keeps the elbow bent at 90°, climbed with α = 0.5
# (at the start ∇H is 1.33 rad, so the null-space joint speed it asks is about 0.7 rad/s).
# The module sits next to this file: `python:` plugins are imported from the config file's
# folder first. The experiment itself is the packaged src/redqp/experiments/paper_joint_limits.yaml.
#
#   redqp run configs/custom_cost.yaml               # into results/custom_cost/
name: custom_cost
description: The joint-limit experiment with a cost of your own (custom_cost.py), the elbow kept at 90°.
experiments:
  custom_cost:
    config: ../src/redqp/experiments/paper_joint_limits.yaml
    set:
      outer.alpha: 0.5
      outer.cost: {python: "custom_cost:elbow_cost", params: {elbow_deg: 90}}
