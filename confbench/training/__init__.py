"""Training the learned baselines on a user's data: ``confbench train`` (torch: the ``baselines`` extra).

One job per module: :mod:`.schedules` (the papers' schedules as presets, no torch),
:mod:`.labels` (targets, numpy/OpenCV), :mod:`.sampling` (patches and crops, numpy),
:mod:`.data` (frames and inputs through the run's adapters and sources), :mod:`.models` (torch
definitions), :mod:`.loop` (optimiser steps, resumable checkpoints), :mod:`.export` (ONNX +
sidecar into the model cache), :mod:`.command` (the subcommand). Importing this package imports
no torch; ``baselines/`` (repository scripts) uses the same pieces.
"""
