# /deder/kg: the subgraph g that the retriever V took from the embodied KG for one step.
# header.stamp: when the step's observation reached kg_node (wall clock), carried end to end.
std_msgs/Header header
uint64 episode
uint64 step
# The task description h of the episode.
string task
# The retrieved triples, most relevant first.
Triple[] triples
# Size of the whole embodied KG the subgraph came from.
uint64 total_triples
# U + V time for this step, milliseconds.
float64 latency_ms
# Every entity name of the whole KG: the objects a constrained plan may name.
string[] entities
# Plans that made no progress in this situation; the planner's no-progress guard skips them.
string[] avoid
# The plans the whole KG affords now (where the agent is, what it holds, what is where and open):
# constrained decoding writes only these. Empty: no restriction (a publisher that does not say).
string[] afford
