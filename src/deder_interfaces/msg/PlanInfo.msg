# /deder/plan_info: the plan a_t of one step with the rationales it came from and each stage's latency.
# (/deder/plan carries the same plan as a plain std_msgs/String for the simplest subscriber.)
# header.stamp: the stamp of the step's observation, carried end to end.
std_msgs/Header header
uint64 episode
uint64 step
# A Table A.6 plan string, e.g. "PickupObject Apple CounterTop", or "End".
string plan
string[] rationales
# kg, wait_reasoner, reasoner, wait_planner, planner.
StageLatency[] latencies
