"""The paper's robot (method.md sections 1-4): the world, the LiDAR, the potential field, the
vehicle's step and the episode loop with its ground-truth stuck detector.

Nothing here knows a predictor or a scenario file: the predictors (:mod:`lmcore.predictors`)
only observe the :class:`~lmcore.method.simulator.StepRecord` of each step.
"""
