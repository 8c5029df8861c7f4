"""CPU ground truths and metrics that the GPU effects are tested against."""
