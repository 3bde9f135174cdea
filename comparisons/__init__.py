"""Peers of the BBH (one adapter module each under peers/) and the experiments comparing them.

Installed beside ``bbh`` as the top-level package ``comparisons``.
"""
