"""The follower's firmware app: camera blocks, DES (11-16), controller (17), gain law (19)."""
