"""Coordination: the Hoplites-style market, plans and their balance, risk, the strategy base."""
