"""Neuroevolution, the trainer's `ga`: evolution.py (the genetic algorithm, OpenAI-ES, the
deployed network), training.py (generations fanned out, logged and checkpointed)."""
