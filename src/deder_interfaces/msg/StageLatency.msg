# How long one stage of a step took: kg (U + V), reasoner (Phi_R), planner (Phi_P), or a wait between them.
string stage
float64 ms
