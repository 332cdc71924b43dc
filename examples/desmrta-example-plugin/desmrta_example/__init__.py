# file: desmrta_example/__init__.py
"""An example desmrta plugin: strategies ``nearest-first`` and ``threshold``, perception ``ring``."""
