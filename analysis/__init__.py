"""Analyses of quicr-traffic results and models: equilibria, reward alignment and sensitivity."""
