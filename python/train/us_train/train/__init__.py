"""Training commands: behaviour cloning, quality head, post-optimization, evaluation, export."""
