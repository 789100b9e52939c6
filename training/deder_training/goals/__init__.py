"""The learned goal reader's data, training and scoring (issue 41; the reader itself is
``deder_kg_node.goal_reader``, the CLI ``deder goals``, docs/goal_reader.md)."""
