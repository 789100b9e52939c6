"""The learning layer: distillation (Algorithm 1), copy pretraining, tokenizer, model sizes, the training
workers and their optimizer state."""
