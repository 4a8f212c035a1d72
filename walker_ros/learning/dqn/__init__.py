"""The branching DQN: dqn.py (networks, replay, update, the deployed act), training.py (the
loop)."""
