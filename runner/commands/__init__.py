"""One module per CLI sub-command, each exposing a click command named ``command``."""
