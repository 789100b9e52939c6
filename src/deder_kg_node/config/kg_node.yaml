# KgNode parameters (ROS params file: ros2 run deder_kg_node kg_node --ros-args --params-file <this>).
kg_node:
  ros__parameters:
    checkpoint: ""              # DederPolicy checkpoint dir; V's settings come from its kg_config.json
    plan_timeout_s: 10.0        # how long observation t waits for the plan of step t-1
    max_pending: 64             # queued observations before the oldest are dropped
    diagnostics_period_s: 1.0   # period of /diagnostics reports
    # The serving keys default to the policy folder's serving.json (how the policy was scored); uncomment to override.
    # search_memory: true       # the guard's search memory (KnowledgeGraph.avoid); false leaves it out
    # translate_goal: true      # a human instruction read as the goal template Φ_R's first goal rationale grounds to
    # max_steps: 50             # plans a /deder/run_task goal issues at most when it sets none
    # V's knobs default to the checkpoint's kg_config.json (what training used); uncomment to override.
    # delta: 0.3                # retrieval threshold δ, a cosine in [-1, 1]
    # top_k: 32                 # most triples retrieved
    # encoder: "minilm"         # relevance encoder: minilm | lexical (read-only)
