# PlannerNode parameters (ros2 run deder_planner_node planner_node --ros-args --params-file <this>).
planner_node:
  ros__parameters:
    checkpoint: ""              # PlanningPolicy save_pretrained dir (required; configure fails without it)
    device: "cpu"               # cpu | cuda | cuda:<n>
    torch_threads: 1            # intra-op CPU threads for torch
    diagnostics_period_s: 1.0   # period of /diagnostics reports
    autostart: true             # configure + activate at start-up; false: a lifecycle manager does (deder up, the launch files)
    # The serving keys default to the policy folder's serving.json (beside the checkpoint: how the policy
    # was scored); max_new_tokens to the checkpoint's config. Uncomment to override.
    # max_new_tokens: 40        # most tokens of one plan string (paper: 40)
    # num_beams: 3              # beam size of the plan decoder (paper: 3)
    # constrained: false        # free decoding: any plan string, not only Table A.6 plans over the KG's objects
    # afford: false             # with constrained decoding, any such plan, not only those the KG affords
    # guard: false              # no-progress guard off: the paper's plain beam argmax
