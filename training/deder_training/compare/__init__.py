"""deder compare: the paper's baselines and ablations as rows of one harness (methods, harness, tables)."""
