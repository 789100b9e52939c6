# /deder/rationales: the m rationales the reasoning-policy Phi_R wrote for one step.
# header.stamp: the stamp of the step's observation, carried end to end.
std_msgs/Header header
uint64 episode
uint64 step
string task
# The query each rationale answers (goal, state, plan_history, subgoal, return_to_go, target,
# next_action_type), one per rationale, in the same order; empty when the writer does not say.
string[] queries
string[] rationales
# Phi_R time, milliseconds.
float64 latency_ms
# The stages before Phi_R (kg, wait_reasoner).
StageLatency[] upstream_latencies
