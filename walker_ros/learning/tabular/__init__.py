"""The seed paper's tabular learners: tabular.py (Q-learning, Monte Carlo and their episode
loops), training.py (the run folder: logs, checkpoint, model)."""
