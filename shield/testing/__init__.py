"""Test support, outside the trusted base: the closed-loop falsification engine
(:mod:`.falsify`, a world integrator and campaign engine that ``python -m shield fuzz`` runs)
and the Hypothesis strategies for scenes and configs (:mod:`.strategies`; the alias
``shield.strategies`` keeps its old name importable).

Nothing here decides a verdict: the verifier, the dynamics, the closed forms, the tracker and
the batch API do, and they are what ``make mutation`` mutation-tests. ``import shield`` imports
neither module (Hypothesis is not a runtime dependency); the command line imports the engine
only when a command needs it.
"""
