"""Policies as the nodes run them: every learner's act(obs) loaded by name or file, in numpy
(onnxruntime for ONNX actors), the deployed `.npz` files, export, and the shipped models. No
torch and nothing from walker_ros.learning: only a torch `.pt` given as a model loads torch."""
