"""fuzzyseg: mobile robot localization with fuzzy segments (Herrero-Pérez et al., 2013).

The pipeline, one module per stage::

    log -> readings -> fuzzy segments -> local map -> possibility grid -> estimates -> report
    io/    records     segments/         fusion.py    grid/               localize.py  report/
"""

__version__ = "0.1.0"
