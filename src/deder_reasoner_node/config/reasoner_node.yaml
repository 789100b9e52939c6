# ReasonerNode parameters (ros2 run deder_reasoner_node reasoner_node --ros-args --params-file <this>).
reasoner_node:
  ros__parameters:
    checkpoint: ""              # ReasoningPolicy save_pretrained dir (required; configure fails without it)
    device: "cpu"               # cpu | cuda | cuda:<n>
    torch_threads: 1            # intra-op CPU threads for torch
    diagnostics_period_s: 1.0   # period of /diagnostics reports
    autostart: true             # configure + activate at start-up; false: a lifecycle manager does (deder up, the launch files)
    # Decoding defaults to the checkpoint's own config (what the in-process policy uses); override here.
    # Φ_R decodes the m rationales greedily in one batched call, so there is no beam size.
    # max_new_tokens: 16        # most tokens per rationale
