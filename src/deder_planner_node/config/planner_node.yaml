# PlannerNode parameters (ros2 run deder_planner_node planner_node --ros-args --params-file <this>).
planner_node:
  ros__parameters:
    checkpoint: ""              # PlanningPolicy save_pretrained dir (required; configure fails without it)
    device: "cpu"               # cpu | cuda | cuda:<n>
    torch_threads: 1            # intra-op CPU threads for torch
    diagnostics_period_s: 1.0   # period of /diagnostics reports
    autostart: true             # configure + activate at start-up; false: a lifecycle manager does (deder up, the launch files)
    # Decoding defaults to the checkpoint's own config (what the in-process policy uses); override here.
    # num_beams: 3              # beam size of the plan decoder (paper: 3)
    # max_new_tokens: 40        # most tokens of one plan string (paper: 40)
    # constrained_decoding: true  # restrict decoding to Table A.6 plans over the objects in the KG
    # afford: false             # with constrained decoding, any such plan, not only those the KG affords
    # avoid_futile_repeat: false  # no-progress guard off: the paper's plain beam argmax
