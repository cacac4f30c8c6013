"""PAD learning package."""
