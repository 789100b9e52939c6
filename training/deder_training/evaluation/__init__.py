"""The evaluation layer: the SR/GC harness, ALFWorld games, sharding, plots, the evaluated policies
(DederPolicy, the baselines) and the policy directory they load from."""
