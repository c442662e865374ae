"""The embedded depth network: config (no torch), U-Net, safetensors checkpoints."""
