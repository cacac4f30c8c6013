"""PAD perception package."""
