"""The Autonomous Rendezvous Transformer: tokens, network, training, checkpoints (and rollout)."""
