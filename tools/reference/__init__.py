"""The PyTorch and numpy references the engine's goldens and fixtures come from:
`atppnet_ref` (the network, written from the spec), `metrics_ref` (the one metric
reference: projection and metrics, float32 like the authors or float64 exact, torch-free), `presets` (configuration presets), and the generators
`make_goldens`, `make_metric_fixtures`, `verify_goldens`, `ablate`."""
