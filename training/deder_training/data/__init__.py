"""The data layer: D_exp (the expert and its tasks), the evaluation categories, synthetic rows, and the
on-policy aggregation rounds' rows."""
