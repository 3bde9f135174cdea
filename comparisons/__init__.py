"""Peers of the BBH (one adapter module each under peers/) and the experiments comparing them
(throughput, hit and image diffs, accuracy, convergence, the stability suite, the report).

Installed as ``bbh.comparisons`` (the source folder is the top-level ``comparisons/``). It
imports ``bbh`` and ``bbh.mitsuba``; nothing in those imports it back.
"""
