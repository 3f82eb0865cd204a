"""Analyses of a trained model, off the training's hot path: how its reward and features
are tuned to the retinal slip (:mod:`.slip`), and Gabor fits of its bases (:mod:`.gabor`)."""
