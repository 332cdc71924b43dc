"""Scenario and spec data: the frozen, validated dataclasses a scenario file is parsed into.

The bottom layer above :mod:`desmrta.errors`: the schema parser, the scenario spec, the
static world and ``--set`` overrides; it imports no other part of desmrta.
"""
