# KgNode parameters (ROS params file: ros2 run deder_kg_node kg_node --ros-args --params-file <this>).
kg_node:
  ros__parameters:
    checkpoint: ""              # DederPolicy checkpoint dir: δ and encoder come from its KG config ("" = below)
    delta: 0.5                  # retrieval threshold δ of V, in [0, 1]
    encoder: "lexical"          # sentence encoder E(.) of V: lexical | minilm
    plan_timeout_s: 10.0        # how long observation t waits for the plan of step t-1
    max_pending: 64             # queued observations before the oldest are dropped
    diagnostics_period_s: 1.0   # period of /diagnostics reports
