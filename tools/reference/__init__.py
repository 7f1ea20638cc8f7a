"""The PyTorch and numpy references the engine's goldens and fixtures come from:
`atppnet_ref` (the network, written from the spec), `loss_ref` (the reference loss
module's metrics and projection), `metrics_np` (torch-free metrics, float32 like the
authors' preprocessing), `presets` (configuration presets), and the generators
`make_goldens`, `make_metric_fixtures`, `verify_goldens`, `ablate`."""
