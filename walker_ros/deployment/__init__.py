"""Policies as the nodes run them: every learner's act(obs) loaded by name or file, ONNX
actors, export, and the shipped models."""
