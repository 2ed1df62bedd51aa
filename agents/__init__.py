"""Learned speed controllers (SB3 training, law search, analysis).

Planned in issue 4; nothing is implemented here yet.
"""
