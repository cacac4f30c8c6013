"""PAD executor package."""
