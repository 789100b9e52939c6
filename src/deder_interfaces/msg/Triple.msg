# One fact (subject, relation, object) of the embodied knowledge graph, e.g. Apple / On / CounterTop.
string subject
string relation
string object
