"""rfdan: learned sensor control for RF spectrum monitoring.

A reimplementation of "Sensor Control for Information Gain in Dynamic, Sparse and
Partially Observed Environments" (Burns, Sundaresan, Sequeira, Sadhu; SRI International):
Deep Anticipatory Networks (DANs) with ConvLSTM layers that choose which band of a wide
spectrum a band-limited receiver looks at, so that it can report every band's state at
every step. One concept per file; ``docs/index.md``
maps the concepts to the paper's sections and to the files.
"""
__version__ = "0.1.0"
