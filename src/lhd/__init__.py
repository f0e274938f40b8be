"""lhd: Language-conditioned Heat-inspired Diffusion."""
